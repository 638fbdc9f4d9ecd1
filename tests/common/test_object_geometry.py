"""Object geometry and the surface sampler."""

from __future__ import annotations

import numpy as np
import pytest

from rg_common.objects import OBJECT_NAMES, OBJECTS
from rg_common import object_geometry as ob


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_size_matches_facts_sheet(name):
    np.testing.assert_allclose(ob.object_model(name).size_m(), OBJECTS[name].size_m, atol=ob.SIZE_TOL_M)


def test_masses():
    for name in OBJECT_NAMES:
        m = ob.object_model(name)
        if m.multi_part:
            assert m.mass_kg() == pytest.approx(ob.MULTI_PART_DENSITY_KG_M3 * m.volume_m3())
        else:
            assert m.mass_kg() == ob.SINGLE_PART_MASS_KG
    assert ob.object_model("cube_w_opening").multi_part and ob.object_model("mug").multi_part
    # the open cube is the cube minus its 48 mm pocket, less what its 5 mm edge rounding removes:
    # at most the 12 outer edges' and the 4 rim edges' (1 - pi/4) r^2 per metre of edge
    sharp = 0.068 ** 3 - 0.048 * 0.048 * 0.048
    r = ob.CUBE_OPENING_EDGE_ROUND_M
    loss_bound = (12 * 0.068 + 2 * 4 * 0.068) * (1 - np.pi / 4) * r * r  # outer edges + the rim's inner and outer edges
    vol = ob.object_model("cube_w_opening").volume_m3()
    assert sharp - 2 * loss_bound < vol < sharp


def test_union_volume_counts_overlaps_once():
    # two 20 mm cubes overlapping in a 10 x 20 x 20 mm slab: 1.5 cubes of union (closed form)
    a = ob._box((0, 0, 0), (0.02, 0.02, 0.02))
    b = ob._box((0.01, 0, 0), (0.03, 0.02, 0.02))
    m = ob.ObjectModel("two", (a, b))
    assert m.volume_m3() == pytest.approx(1.5 * 0.02 ** 3, rel=1e-3)
    # a sharp box inside a rounded one adds nothing: the union is the swept box
    outer = ob._box((-0.02, -0.02, -0.02), (0.02, 0.02, 0.02), 0.006)
    inner = ob._box((-0.01, -0.01, -0.01), (0.01, 0.01, 0.01))
    assert ob.ObjectModel("nested", (outer, inner)).volume_m3() == pytest.approx(outer.volume_m3(), rel=2e-3)
    # disjoint parts: exactly the sum
    far = ob._box((0.05, 0, 0), (0.06, 0.01, 0.01))
    assert ob.ObjectModel("apart", (a, far)).union_fraction() == 1.0


def test_sim_object_mass_is_the_union_mass():
    """MuJoCo integrates each geom's own mesh at the scaled density: the body weighs mass_kg."""
    import mujoco

    from rg_sim.mjcf import build_model

    for name in ("cube_w_opening", "mug", "prism_w_handle", "cube"):
        model = build_model(name, 0.002)
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
        assert model.body_mass[body] == pytest.approx(ob.object_model(name).mass_kg(), rel=1e-4), name


def test_cup_edges_are_rounded():
    """The authors' clouds of the open cube and the mug have rounded outer edges; ours are rounded
    by half the wall: a point just inside the sharp corner is outside the object."""
    for name, wall in (("cube_w_opening", ob.CUBE_OPENING_WALL_M), ("mug", ob.MUG_WALL_M)):
        m = ob.object_model(name)
        o, r = 0.034, wall / 2
        probe = np.array([[o - 0.2 * r, -(o - 0.2 * r), 0.0]])  # near a vertical outer edge
        assert not m.inside(probe)[0], name
        assert m.inside(np.array([[o - 0.2 * r, 0.0, 0.0]]))[0], name  # the flat face is still there
        # the rim is flat from its sharp inner edge to the outer rounding, as the authors' clouds
        top = m.bounds_m()[1][2]
        i = o - wall
        assert m.inside(np.array([[i + 1e-4, 0.0, top - 1e-4], [o - r, 0.0, top - 1e-4]])).all(), name
        assert not m.inside(np.array([[o - 0.2 * r, 0.0, top - 0.2 * r]]))[0], name  # the outer top edge is round


def test_rounded_cube_volume_is_the_swept_box():
    r, h = ob.EDGE_ROUND_M, 0.034
    i = h - r
    # volume of a box swept by a sphere: inner box + 6 slabs + 12 quarter cylinders + 8 octants
    exact = (2 * i) ** 3 + 6 * (2 * i) ** 2 * r + 12 * (2 * i) * np.pi * r * r / 4 + 4 / 3 * np.pi * r ** 3
    assert ob.object_model("cube").volume_m3() == pytest.approx(exact, rel=5e-3)


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_sampler_is_seeded_and_on_the_outer_surface(name):
    a = ob.sample_surface(name, 512, seed=4)
    b = ob.sample_surface(name, 512, seed=4)
    c = ob.sample_surface(name, 512, seed=5)
    assert a.shape == (512, 3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    m = ob.object_model(name)
    lo, hi = m.bounds_m()
    assert np.all(a >= lo - 1e-9) and np.all(a <= hi + 1e-9)
    # on the boundary of the union: inside (or on) some part, and outside every part when pushed out a bit
    assert np.all(m.inside(a, tol_m=1e-7))
    for p in a[:64]:
        probe = p + 1e-4 * np.stack([np.eye(3), -np.eye(3)]).reshape(6, 3)
        assert not np.all(m.inside(probe, tol_m=-1e-9)), "a sample lies strictly inside the object"


def test_open_cube_has_no_samples_on_internal_faces():
    pts = ob.sample_surface("cube_w_opening", 4000, seed=0)
    # the floor slab's top under the walls and the walls' faces inside the slab are internal
    o, w, zf = 0.034, ob.CUBE_OPENING_WALL_M, ob.CUBE_OPENING_FLOOR_Z_M
    linf = np.max(np.abs(pts[:, :2]), axis=1)
    under_walls = (np.abs(pts[:, 2] - zf) < 1e-9) & (linf > o - w + 1e-6)
    assert not under_walls.any()
    in_slab = (pts[:, 2] < zf - 1e-6) & (np.abs(linf - (o - w)) < 1e-9)
    assert not in_slab.any()
    # the pocket's floor and the inner walls are there
    assert ((np.abs(pts[:, 2] - zf) < 1e-9) & (linf < o - w)).sum() > 50


def test_chamfer_of_identical_clouds_is_zero_and_symmetric():
    from rg_lab.studies.chamfer import chamfer_m

    a = ob.sample_surface("cube", 300, 0)
    b = ob.sample_surface("mug", 300, 0)
    assert chamfer_m(a, a) == 0.0
    assert chamfer_m(a, b) == pytest.approx(chamfer_m(b, a))


@pytest.mark.slow
def test_chamfer_against_the_authors_clouds():
    """The handouts' clouds (../shared beside the checkout, or $RG_AUTHORS_CLOUDS)."""
    from rg_lab.studies.chamfer import compare, default_data_dir

    rows = compare(default_data_dir(), seed=0)
    assert {(r["split"], r["object"]) for r in rows} >= {("train", n) for n in ("cube", "cube_w_opening", "mug", "rectangular", "rectangular2")}
    for r in rows:
        # within a millimetre of what sampling alone gives (1.5 mm for the noisier test clouds)
        assert r["chamfer_mm"] < r["sampling_floor_mm"] + (1.0 if r["split"] == "train" else 1.5), r
        if r["split"] == "train":
            assert abs(r["their_bbox_centre_mm"][0]) < 0.1  # their frame is centred in x like ours


def test_chamfer_command_fails_clearly_without_data(tmp_path, capsys):
    from rg_lab.studies.chamfer import main

    assert main(["--data", str(tmp_path / "missing")]) == 2
    assert "not found" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["cube", "mug"])
def test_part_meshes_are_wound_outward_and_cover_the_hull(name):
    for part in ob.object_model(name).parts:
        v, tri = part.mesh()
        a, b, c = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
        normal = np.cross(b - a, c - a)
        assert np.all(np.einsum("ij,ij->i", normal, a - v.mean(axis=0)) > 0)  # convex: outward = away from the centre
        area = 0.5 * np.linalg.norm(normal, axis=1).sum()
        assert area == pytest.approx(part.hull().area, rel=1e-9)

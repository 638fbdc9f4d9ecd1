"""``train_all.refresh_onnx``: a retrained model's ONNX export is written again, or, without the
export extra, named as stale with the command that fixes it (the planner's onnx runtime would
otherwise score with the old weights)."""

from __future__ import annotations

from rg_lab.train.train_all import ONNX_EXPORT_COMMAND, refresh_onnx


def _models(tmp_path, names):
    for n in names:
        (tmp_path / f"{n}.pt").write_bytes(b"weights")
        (tmp_path / f"{n}.onnx").write_bytes(b"old export")


def test_retrained_models_are_exported_again(tmp_path):
    _models(tmp_path, ["unified", "mug", "cube"])
    calls, lines = [], []

    def exporter(pt):
        calls.append(pt.name)
        pt.with_suffix(".onnx").write_bytes(b"new export")
        return pt.with_suffix(".onnx"), 1e-7

    assert refresh_onnx(tmp_path, ["unified", "mug", "absent"], exporter=exporter, log=lines.append) == []
    assert calls == ["unified.pt", "mug.pt"]  # only the retrained ones that exist
    assert (tmp_path / "mug.onnx").read_bytes() == b"new export"
    assert (tmp_path / "cube.onnx").read_bytes() == b"old export"


def test_a_failed_export_is_reported_and_the_rest_goes_on(tmp_path):
    _models(tmp_path, ["unified", "mug"])
    lines = []

    def exporter(pt):
        if pt.stem == "unified":
            raise RuntimeError("onnxruntime differs from torch")
        return pt.with_suffix(".onnx"), 0.0

    assert refresh_onnx(tmp_path, ["unified", "mug"], exporter=exporter, log=lines.append) == ["unified"]
    assert any("unified.pt failed" in line and "differs" in line for line in lines)


def test_without_the_export_extra_the_stale_exports_are_named(tmp_path, monkeypatch):
    import builtins

    _models(tmp_path, ["unified"])
    real_import = builtins.__import__

    def no_onnx(name, *args, **kwargs):
        if name in ("onnx", "onnxscript"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_onnx)
    lines = []
    assert refresh_onnx(tmp_path, ["unified"], log=lines.append) == ["unified"]
    assert len(lines) == 1 and "stale" in lines[0] and ONNX_EXPORT_COMMAND in lines[0]
    assert (tmp_path / "unified.onnx").read_bytes() == b"old export"  # nothing written

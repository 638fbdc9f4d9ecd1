"""``rg lab baseline``'s report (``rg_lab.eval.baseline``) from synthetic rows."""

from __future__ import annotations

from rg_lab.eval.baseline import contact_lines, markdown, summarise


def _row(pair: int, success: bool, termination: str, early: list[float], grasp_ok: bool = True) -> dict:
    return {"object": "mug", "pair": pair, "grasp_ok": grasp_ok, "success": success, "termination": termination,
            "steps": 300, "final_pos_error_m": 0.002, "final_orientation_error": 0.04,
            "contact_lost_share": early, "contact_lost_share_early": early}


def test_the_report_gives_the_early_contact_loss_by_outcome():
    rows = [_row(0, True, "reached", [0.0, 0.1, 0.1, 0.2]),      # mean 0.10
            _row(1, False, "dropped", [0.8, 0.6, 0.4, 0.2]),     # mean 0.50
            _row(2, False, "timeout", [0.1, 0.1, 0.1, 0.1]),     # mean 0.10
            _row(3, False, "dropped", [1.0, 1.0, 1.0, 1.0], grasp_ok=False)]  # not an episode
    line = contact_lines(rows)[-1]
    assert "successes 0.10 (1), failures 0.30 (2), drops 0.50 (1)" in line
    md = markdown(summarise(rows), {}, rows)
    assert line in md and "| mug | 3 | 33 % |" in md


def test_rows_without_contact_counts_give_no_contact_line():
    rows = [_row(0, True, "reached", [0.0] * 4)]
    del rows[0]["contact_lost_share_early"]
    assert contact_lines(rows) == []


def test_the_recorded_command_parses_back_to_the_settings():
    """settings.json names the command that made it: the baseline's own parser takes it and
    gives the recorded settings (the committed folder's, written before the command was)."""
    import json
    import shlex
    from pathlib import Path

    from rg_lab.eval.baseline import build_parser, recorded_command

    settings = json.loads((Path(__file__).resolve().parents[2] / "results" / "controller_baseline" / "settings.json").read_text())
    settings.pop("command", None)
    command = recorded_command(settings)
    args = build_parser().parse_args(shlex.split(command)[3:])
    assert args.objects.split(",") == settings["objects"] and args.pairs == settings["pairs_per_object"]
    assert args.steps == settings["steps"] and args.seed == settings["seed"]
    assert not args.nominal and args.final_approach and args.set == []
    from rg_lab.eval.protocol import NOMINAL

    nominal = {**settings, "randomisation": NOMINAL.to_dict(), "controller_overrides": {"reach_margin": 0.1}}
    args = build_parser().parse_args(shlex.split(recorded_command(nominal))[3:])
    assert args.nominal and args.set == ["reach_margin=0.1"]

"""The README's key table and commands stay in step with the code."""

from __future__ import annotations

import re
import tomllib

from rg_common import keys
from tests.zenoh_helpers import REPO

README = (REPO / "README.md").read_text()


def test_readme_key_table_lists_every_key():
    listed = set(re.findall(r"^\| `(rg/[^`]+)` \|", README, flags=re.M))
    expected = {k.replace("rg/rg3/", "rg/<hand>/") for k, _ in keys.table()}
    assert listed == expected


def test_ci_runs_the_readme_test_command():
    m = re.search(r"# 2\. the whole test suite\n(.+)\n", README)
    assert m, "README lost its test command"
    assert m.group(1).strip() in (REPO / ".ci" / "run").read_text()


def test_every_service_has_a_readme_and_an_entry_point():
    for pp in (REPO / "services").glob("*/pyproject.toml"):
        proj = tomllib.loads(pp.read_text())["project"]
        assert proj.get("scripts"), f"{pp.parent.name} has no console entry point"
        assert (pp.parent / "README.md").exists(), f"{pp.parent.name} has no README"

"""The ``ftcontrol`` command, run as a user runs it (a subprocess of the installed script)."""

from __future__ import annotations

import json

from tests.conftest import DATA, cli


def test_verify_json_reports_every_check_passing_for_both_models() -> None:
    res = cli("verify", "--json", "--states", "20")
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["passed"] is True
    models = {c["model"] for c in report["checks"]}
    assert models == {"planar_2dof", "scara_3dof"}
    assert all(c["passed"] and c["max_rel"] <= c["tol"] for c in report["checks"])


def test_verify_table_on_a_path_with_skipped_hand_checks() -> None:
    res = cli("verify", "--model", str(DATA / "spatial_3dof.xml"), "--states", "10")
    assert res.returncode == 0, res.stderr
    assert "skipped: joint j2 axis" in res.stdout and "all checks pass" in res.stdout


def test_verify_unknown_model_exits_2_and_lists_models() -> None:
    res = cli("verify", "--model", "nope")
    assert res.returncode == 2
    assert "unknown model 'nope'" in res.stderr and "scara_3dof" in res.stderr
    assert res.stdout == ""

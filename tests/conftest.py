"""Shared fixtures: the bundled arms, loaded once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

import ftcontrol

DATA = Path(__file__).parent / "data"
MODELS = ftcontrol.available_models()


@pytest.fixture(scope="session", params=MODELS)
def arm(request: pytest.FixtureRequest) -> ftcontrol.Arm:
    """Each bundled arm in turn."""
    return ftcontrol.load_arm(request.param)


@pytest.fixture(scope="session")
def scara() -> ftcontrol.Arm:
    """The redundant SCARA (3 joints)."""
    return ftcontrol.load_arm("scara_3dof")


#: A tiny campaign: each joint locks at 0.5 s, with the classic and the fault-tolerant controller.
TINY_LOCKS = """
[fixed]
fault_type = "lock"
fault_time = 0.5

[grid]
fault_joint = [1, 2, 3]
controller = ["classic", "fault_tolerant"]
"""


def campaign_files(tmp: Path, body: str, name: str = "tiny", base_extra: str = "") -> Path:
    """A 1 s SCARA base scenario and a campaign file on it (``body``), in ``tmp``."""
    scenarios = Path(__file__).parents[1] / "scenarios"
    (tmp / "base.toml").write_text(
        f'extends = "{scenarios / "scara_nominal.toml"}"\nduration = 1.0\n{base_extra}'
    )
    path = tmp / "camp.toml"
    path.write_text(f'name = "{name}"\nbase = "base.toml"\nseed = 3\n' + body)
    return path

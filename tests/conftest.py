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

"""Shared fixtures: real clips kept in tests/data (see the README files beside them)."""

from __future__ import annotations

from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"
BANDAI_WALK = DATA / "bandai" / "dataset-2_walk_normal_001.bvh"
BANDAI_10S = DATA / "bandai" / "dataset-2_walk_elderly_004.bvh"
CMU_CGSPEED = DATA / "cmu" / "131_01.bvh"
CMU_FBX = DATA / "cmu" / "07_01_cmu.bvh"


@pytest.fixture(scope="session")
def bandai_walk():
    from blender_addon.core.clip import load_bvh_clip

    return load_bvh_clip(BANDAI_WALK)


@pytest.fixture(scope="session")
def default_humanoid():
    from blender_addon.core.defaults import default_humanoid

    return default_humanoid()

"""Shared fixtures: real clips kept in tests/data (see the README files beside them)."""

from __future__ import annotations

import pytest
from fixture_paths import BANDAI_WALK


@pytest.fixture(scope="session")
def bandai_walk():
    from blender_addon.core.clip import load_bvh_clip

    return load_bvh_clip(BANDAI_WALK)


@pytest.fixture(scope="session")
def default_humanoid():
    from blender_addon.core.defaults import default_humanoid

    return default_humanoid()

"""Paths of the real clips kept in tests/data (see the README files beside them).

A module of its own, not conftest: tests/blender has a conftest too, and `from conftest import`
would pick whichever pytest imported first."""

from __future__ import annotations

from pathlib import Path

DATA = Path(__file__).parent / "data"
BANDAI_WALK = DATA / "bandai" / "dataset-2_walk_normal_001.bvh"
BANDAI_10S = DATA / "bandai" / "dataset-2_walk_elderly_004.bvh"
CMU_CGSPEED = DATA / "cmu" / "131_01.bvh"
CMU_FBX = DATA / "cmu" / "07_01_cmu.bvh"

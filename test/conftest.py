"""Shared pytest fixtures; puts ``test/helpers`` on ``sys.path`` for the test modules.

``scene_cache``: session-wide cache of synthetic scenes, ``scene_cache.get(scenario, seed)``
renders a scene once per test session (about a second each) and hands out the same
``Scene`` object afterwards; treat it as read-only (copy images before modifying them).
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))


class SceneCache:
    """Memoised ``generate_scene`` (and ``generate_sequence``)."""

    def __init__(self):
        self._scenes = {}
        self._sequences = {}

    def get(self, scenario: str, seed: int = 0):
        from suture_perception.synth import generate_scene

        key = (scenario, int(seed))
        if key not in self._scenes:
            self._scenes[key] = generate_scene(scenario, int(seed))
        return self._scenes[key]

    __call__ = get

    def sequence(self, scenario: str, seed: int, n_frames: int, motion: str = "move"):
        from suture_perception.synth import generate_sequence

        key = (scenario, int(seed), int(n_frames), motion)
        if key not in self._sequences:
            self._sequences[key] = generate_sequence(scenario, int(seed), int(n_frames), motion)
        return self._sequences[key]


@pytest.fixture(scope="session")
def scene_cache() -> SceneCache:
    return SceneCache()

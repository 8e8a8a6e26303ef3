# Copyright 2026 suture_perception maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The extra scenes of ``scripts/identity_dump.py`` (``EXTRA``) reach the rare passes and paths its docstring names."""
import dataclasses
import importlib.util
from pathlib import Path

import pytest

from suture_perception.params import load_params
from suture_perception.pipeline import left_pass
from suture_perception.pipeline import passes as P
from suture_perception.stereo import tip_views

pytestmark = pytest.mark.unit
_SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "identity_dump.py"


def _identity_dump():
    spec = importlib.util.spec_from_file_location("identity_dump", _SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_extra_scenes_reach_every_declared_pass_but_the_second_runner_up(scene_cache, monkeypatch):
    reached = set()

    def spy(name, f, ran=lambda result: True):  # records ``name`` when ``ran`` of the result of ``f``
        def spied(*args, **kwargs):
            result = f(*args, **kwargs)
            if ran(result):
                reached.add(name)
            return result
        return spied

    wrapped = tuple(dataclasses.replace(p, when=spy(p.name, p.when, bool)) for p in P.PASSES)
    monkeypatch.setattr(P.walk, "__defaults__", (wrapped,))
    for module, name in ((left_pass, "_ridge_share"), (tip_views, "_right_at_depth")):
        monkeypatch.setattr(module, name, spy(name, getattr(module, name)))
    dump, params = _identity_dump(), load_params()
    for scenario, seed, variant in dump.EXTRA:
        dump.scene_json(dump.VARIANTS[variant](scene_cache.get(scenario, seed)), params)
    wanted = {p.name for p in P.PASSES} - {"detection", "first", "second runner-up channel"}
    assert wanted | {"_ridge_share", "_right_at_depth"} <= reached

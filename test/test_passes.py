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

"""The declared passes of ``detect`` (``pipeline.passes.PASSES``) and their driver ``walk``."""
import numpy as np
import pytest

from suture_perception.errors import NotFoundError
from suture_perception.params import SCHEMA, load_params
from suture_perception.pipeline import passes as P
from suture_perception.pipeline.left_pass import changed_values
from suture_perception.pipeline.results import Outcome, PassResult
from test_detect_left import _gap_scene, _spiral_scene

pytestmark = pytest.mark.unit


def test_declared_passes_change_schema_parameters():
    """Each level starts with a pass that always runs on the parameters as given; every parameter a
    pass changes is a schema parameter, and its value from the defaults is valid."""
    params = load_params()
    for level in P.Level:
        passes = [p for p in P.PASSES if p.level is level]
        assert len({p.name for p in passes}) == len(passes)
        assert not passes[0].changes and passes[0].when(None)
    for p in P.PASSES:
        for key in p.changes:
            section, _, name = key.partition(".")
            assert name in SCHEMA[section], (p.name, key)
        params.replace(**changed_values(params, p.changes))


def test_walk_runs_in_order_keeps_what_stands_and_reuses_a_repeated_run():
    """A pass runs when its condition holds of the walk so far, its result replaces the answer only
    when it stands, and a pass with the run and changed values of an earlier one takes its result."""
    calls = []

    def run(w, params):
        calls.append(params.binarize.hysteresis)
        return PassResult(Outcome.FOUND, found=len(calls)) if len(calls) > 1 else PassResult(
            Outcome.NOT_FOUND, error=NotFoundError("none"))

    lower = {"binarize.hysteresis": lambda p: 0.5 * p.binarize.hysteresis}
    failed = lambda w: w.answer.found is None  # noqa: E731
    passes = (P.Pass("a", P.Level.LEFT, {}, P._always, run, P._always),
              P.Pass("other level", P.Level.DETECTION, {}, P._always, run, P._always),
              P.Pass("b", P.Level.LEFT, lower, failed, run, P._found),
              P.Pass("c", P.Level.LEFT, lower, P._always, run, lambda w, r: False),
              P.Pass("d", P.Level.LEFT, {}, failed, run, P._always))
    params = load_params()
    w = P.Walk(params=params)
    answer = P.walk(P.Level.LEFT, w, passes)
    assert calls == [params.binarize.hysteresis, 0.5 * params.binarize.hysteresis]
    assert list(w.results) == ["a", "b", "c"] and w.results["c"] is w.results["b"]
    assert w.kept == "b" and answer.found == 2


def _left_walk(img, clicks, params):
    w = P.LeftWalk(params=params, left=img, r=P.darkness_image(img, params.binarize),
                   tip_click=np.asarray(clicks[0], float), grasp_click=np.asarray(clicks[1], float), timing={})
    return P.walk(P.Level.LEFT, w), w


def test_the_rescue_pass_stands_over_a_long_faded_stretch():
    """Without gap bridging, both passes' outlines end at the faded stretch and miss the grasp click:
    the rescue pass bridges it; with its hysteresis no lower than the retry's it does not run."""
    params = load_params().replace(keypoints__bridge_widths=0.0)
    _, img, clicks = _gap_scene(fade=0.45)
    answer, w = _left_walk(img, clicks, params)
    assert {k: r.outcome for k, r in w.results.items()} == {
        "first": Outcome.MISSED_GRASP, "retry": Outcome.MISSED_GRASP, "rescue": Outcome.FOUND}
    assert w.kept == "rescue" and answer.found is not None
    answer, w = _left_walk(img, clicks, params.replace(binarize__rescue_hysteresis=params.binarize.retry_hysteresis))
    assert list(w.results) == ["first", "retry"] and answer.outcome is Outcome.MISSED_GRASP


def test_the_nearer_pass_and_a_rescue_that_does_not_stand():
    """Spiral: with the outer turn faint, the retry pass carries the first pass's thread on to it
    (the nearer pass stands); with a stretch missing, the rescue's result does not follow the retry's
    pieces and the refusal of the unconnected nearer thread stands."""
    params = load_params()
    _, img, clicks, _ = _spiral_scene(0.45, 0.4, 1.0)
    answer, w = _left_walk(img, clicks, params)
    assert list(w.results) == ["first", "nearer"] and w.kept == "nearer" and answer.outcome is Outcome.FOUND
    _, img, clicks, _ = _spiral_scene(0.0, 0.35, 0.5)
    answer, w = _left_walk(img, clicks, params)
    assert list(w.results) == ["first", "retry", "rescue"] and w.kept == "retry"
    assert answer.outcome is Outcome.NEARER_THREAD and "nearest the grasp click" in str(answer.error)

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

"""``binarize.channel: auto``: colour channels of about the chosen one's contrast tried before max
(``channel._ranked``), a runner-up's result only when it is what the clicks designate (``passes.PASSES``)."""
import numpy as np

from suture_perception.params import load_params

PARAMS = load_params()


def test_ranked_channels_near_equal_colour_channels_before_max():
    from suture_perception.left.channel import _ranked

    peaks = np.array([0.90, 0.80, 0.20, 0.50])  # b, g, r, max: a red thread on white is dark in B and G
    assert _ranked(peaks, "b", 1.2) == ["b", "g", "max"]
    assert _ranked(np.array([0.90, 0.60, 0.20, 0.50]), "b", 1.2) == ["b", "max"]  # g far behind
    assert _ranked(np.array([0.50, 0.48, 0.20, 0.49]), "max", 1.2) == ["max"]     # max chosen: as before
    assert _ranked(np.array([-np.inf, 0.80, 0.75, 0.50]), "g", 1.2) == ["g", "r", "max"]  # clipped b left out


class _Verdict:
    def __init__(self, failed):
        self.failed = failed


class _Result:
    def __init__(self, channel, failed):
        self.channel, self.verdict = channel, _Verdict(failed)


def test_runner_up_channel_must_match_the_clicks():
    from suture_perception.errors import NotFoundError
    from suture_perception.pipeline.passes import DetectionWalk, Level, walk
    from suture_perception.pipeline.results import Outcome, PassResult

    outcome = {}

    def attempt(left, right, params):
        kind = outcome[params.binarize.channel]
        if kind == "none":
            return PassResult(Outcome.NOT_FOUND, error=NotFoundError(params.binarize.channel))
        return PassResult(Outcome.FOUND, found=_Result(params.binarize.channel,
                                                       ["click_distance"] if kind == "far" else []))

    def run():
        w = DetectionWalk(params=PARAMS.replace(binarize__channel="b"), left=None, right=None, tip_click=None,
                          timing={}, attempt=attempt, other_channel=True, runners_up=("g",))
        return walk(Level.DETECTION, w)

    outcome.update(b="none", g="far", max="ok")
    assert run().found.channel == "max"   # g found something the clicks do not designate: passed over
    outcome.update(b="none", g="ok", max="ok")
    assert run().found.channel == "g"
    outcome.update(b="far", g="ok", max="ok")
    assert run().found.channel == "b"     # the first choice is kept as before (its self-check reports it)
    outcome.update(b="none", g="far", max="none")
    answer = run()
    assert answer.found is None and str(answer.error) == "b"


def test_single_channel_image_ranks_max_only():
    from suture_perception.left.channel import choose_channel

    grey = np.full((120, 160), 200, np.uint8)
    assert choose_channel(grey, (80, 60), PARAMS.binarize, PARAMS.ccic, ranked=True) == ["max"]
    assert choose_channel(grey, (80, 60), PARAMS.binarize, PARAMS.ccic) == "max"

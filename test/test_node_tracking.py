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

"""Tracking through the node: a short rendered motion sequence (``synth.motion``, 15 Hz: the thread
slides, drops 100-150 px, rests, then drops beyond the search region) recorded as a bag and replayed,
paced by the node (``test_node_bag.NodeProcess``), into ``suture_perception_node`` with
``node.tracking``. The node publishes a Path for the same frames as the pure operator run in this
process (``bench_tracking.run_sequence``) with the same figures, the issue's targets in small form hold
(every slide frame tracked, lengths within 3 %, grasps within 1 mm of the clicked point by arc length,
the drop re-acquired within 2 frames, no false track), and after the far drop the state is ``lost``.
"""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np

from suture_perception.ros import ros_env

ENV = ros_env.apply()

from suture_perception.params import load_params  # noqa: E402
from suture_perception.ros.conversions import stamp_to_ns  # noqa: E402
from suture_perception.synth.cli import write_scenes_bag  # noqa: E402
from suture_perception.synth.motion import RATE_HZ, generate_motion, tracked_grasp  # noqa: E402
from test_node_bag import NodeProcess, path_points, polyline_length  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from bench_tracking import drop_outcomes, run_sequence  # noqa: E402

SEED = 1
T0 = 1_766_000_000_000_000_000


def test_node_tracks_a_short_motion_sequence_and_reports_lost(tmp_path):
    frames = generate_motion("1x", SEED, short=True)
    expected = run_sequence(frames, load_params().replace(node__tracking=True))
    truths = tracked_grasp(frames)
    # the in-process run meets the targets in small form (the benchmark has the full figures)
    slide = [r for r in expected if r.phase == "slide"]
    assert all(r.good for r in slide), [(r.published, r.length_err, r.grasp_mm, r.error) for r in slide]
    assert [d for d, _ in drop_outcomes(expected, "drop")] in ([0], [1])
    assert not any(r.false for r in expected)
    bag = tmp_path / "motion_bag"
    write_scenes_bag(bag, [f.scene for f in frames], RATE_HZ, k=0, t0_ns=T0)  # clicked on the first frame
    stamps = [T0 + k * int(round(1e9 / RATE_HZ)) for k in range(len(frames))]
    node = NodeProcess(tmp_path, "node.tracking:=true", "node.lost_after:=3")
    try:
        node.replay(bag)  # pair by pair: returns when the node has done the last one
        node.wait_published()
        got = {stamp_to_ns(p.header.stamp): p for p in node.paths}
        assert sorted(got) == [st for st, r in zip(stamps, expected) if r.published]
        for k, (stamp, rec) in enumerate(zip(stamps, expected)):
            if stamp not in got:
                continue
            pts = path_points(got[stamp])
            length_err = abs(polyline_length(pts) - truths[k]["length"]) / truths[k]["length"]
            grasp_mm = 1e3 * np.linalg.norm(pts[-1] - truths[k]["point"])
            assert abs(length_err - rec.length_err) < 1e-3 and abs(grasp_mm - rec.grasp_mm) < 0.05, k
        lost = [s.message for d in node.diags for s in d.status if s.message.startswith("lost")]
        assert lost and node.status()["state"] == "lost", node.messages()[-5:]
        assert not any("internal error" in m for m in node.messages())
    finally:
        code = node.close()
        shutil.rmtree(bag, ignore_errors=True)
    assert code == 0, node.log_path.read_text()[-3000:]

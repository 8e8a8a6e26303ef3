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

"""A short run of benchmarks/fuzz_node.py (issue #20): the real node process over real DDS gets
2,000 hostile messages with valid pairs and a new calibration every second between them; it must
not crash, catch no unexpected exception, leave no shared memory behind, and still give a correct
Path for a valid case afterwards (length within 2 %, grasp within 1 mm of the scene's truth)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from suture_perception.ros import ros_env

REPO = Path(__file__).resolve().parent.parent


def test_short_fuzz_run_over_dds(tmp_path):
    out = tmp_path / "fuzz.json"
    env = ros_env.local_dds_env()
    proc = subprocess.run([sys.executable, str(REPO / "benchmarks" / "fuzz_node.py"), "--count", "2000",
                           "--seed", "7", "--rate", "500", "--calibration-every", "1", "--valid-share", "0.005",
                           "--min-rejected", "250", "--valid-timeout", "120",
                           "--json", str(out), "--log", str(tmp_path / "node.log")],
                          env=env, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    result = json.loads(out.read_text())
    log = (tmp_path / "node.log").read_text(errors="replace")
    assert result["messages"] >= 2000
    assert result["crashes"] == 0, result["crash_details"]
    assert result["internal_errors_caught"] == 0 and "Traceback" not in log, log[-3000:]
    assert result["node_rejected_messages"] > 200  # the hostile messages really reached the node
    assert result["new_calibrations"] >= 2
    assert result["diagnostics_by_level"].get("ERROR", 0) > 0  # the bad input was reported
    case = result["valid_case"]
    assert case["ok"], case
    assert case["length_error_pct"] <= 2.0 and case["grasp_error_mm"] <= 1.0
    assert result["node_segments_seen"] >= 1 and result["shm_left_bytes"] == 0
    assert proc.returncode == 0, proc.stdout[-3000:]

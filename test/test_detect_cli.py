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

"""``suture-perception detect``: JSON output, overlay, exit codes for bad input / no thread."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from left_scene import arc, render
from suture_perception.tools import cli


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    curve = arc()
    cv2.imwrite(str(d / "left.png"), render(curve, width=3.0, seed=21))
    cv2.imwrite(str(d / "blank.png"), np.full((400, 500, 3), 150, np.uint8))
    (d / "bad.yaml").write_text("binarize: [1, 2\n")
    (d / "override.yaml").write_text("suture_perception:\n  ros__parameters:\n    keypoints:\n      eta_2: 40\n")
    (d / "range.yaml").write_text("ccic:\n  eta_1: 0\n")
    (d / "corrupt.png").write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    return d, curve


def _run(capsys, monkeypatch, *argv):
    # only the detect subcommand: the dispatcher imports every subcommand module
    monkeypatch.setattr(cli, "SUBCOMMANDS", {"detect": cli.SUBCOMMANDS["detect"]})
    code = cli.main(["detect", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def test_detect_prints_json_and_writes_files(files, capsys, monkeypatch):
    d, curve = files
    tip = f"{curve[0, 0] + 30:.1f},{curve[0, 1] - 25:.1f}"
    grasp = f"{curve[1000, 0]:.1f},{curve[1000, 1] + 35:.1f}"
    code, out, err = _run(capsys, monkeypatch, "--left", d / "left.png", "--tip", tip, "--grasp", grasp,
                          "--json", d / "out.json", "--overlay", d / "ov.png")
    assert code == 0, err
    doc = json.loads(out)
    assert doc == json.loads((d / "out.json").read_text())
    assert doc["ok"] and np.linalg.norm(np.array(doc["tip_left"]) - curve[0]) < 1.5
    assert len(doc["keypoints_left"]) >= 3 and "total_s" in doc["timing"]
    ov = cv2.imread(str(d / "ov.png"))
    assert ov.shape == (600, 800, 3)
    # a parameter file changes the key point spacing
    code, out2, _ = _run(capsys, monkeypatch, "--left", d / "left.png", "--tip", tip, "--grasp", grasp,
                         "--params", d / "override.yaml")
    assert code == 0 and len(json.loads(out2)["keypoints_left"]) < len(doc["keypoints_left"])


@pytest.mark.parametrize("case", ["missing", "corrupt", "click_syntax", "click_outside", "bad_yaml", "binary_yaml",
                                  "bad_range", "right_without_calibration"])
def test_bad_input_exits_2_with_json(files, capsys, monkeypatch, case):
    d, curve = files
    args = {"--left": d / "left.png", "--tip": "180,275", "--grasp": "400,455"}
    extra = []
    if case == "missing":
        args["--left"] = d / "nope.png"
    elif case == "corrupt":
        args["--left"] = d / "corrupt.png"
    elif case == "click_syntax":
        args["--tip"] = "a,b"
    elif case == "click_outside":
        args["--grasp"] = "400,4550"
    elif case == "bad_yaml":
        extra = ["--params", d / "bad.yaml"]
    elif case == "binary_yaml":
        (d / "binary.yaml").write_bytes(b"\x9c\xff\x00 not text")
        extra = ["--params", d / "binary.yaml"]
    elif case == "bad_range":
        extra = ["--params", d / "range.yaml"]
    else:
        extra = ["--right", d / "left.png"]
    argv = [x for kv in args.items() for x in kv] + extra
    code, out, err = _run(capsys, monkeypatch, *argv, "--json", d / f"{case}.json")
    assert code == 2
    doc = json.loads(out)
    assert doc["ok"] is False and doc["error"]
    assert json.loads((d / f"{case}.json").read_text()) == doc
    assert len(err.strip().splitlines()) == 1


def test_blank_image_exits_1(files, capsys, monkeypatch):
    d, _ = files
    code, out, err = _run(capsys, monkeypatch, "--left", d / "blank.png", "--tip", "200,200", "--grasp", "300,250")
    assert code == 1
    assert json.loads(out)["ok"] is False
    assert len(err.strip().splitlines()) == 1

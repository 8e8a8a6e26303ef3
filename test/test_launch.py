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

"""launch/suture_perception.launch.py: parses, and builds the right Node action.

``launch``/``launch_ros`` are not installable in the venv: the file is executed against
small recording stand-ins of the five classes it uses, and against the real packages only
where they import.
"""
import ast
import importlib.util
import re
import sys
import types
from pathlib import Path

import pytest

from suture_perception.params import NODE_NAME

REPO = Path(__file__).resolve().parent.parent
LAUNCH_FILE = REPO / "launch" / "suture_perception.launch.py"
NODE_TOPICS = {"left/image_raw", "right/image_raw", "left/camera_info", "right/camera_info", "clicks"}


def load(path: Path):
    spec = importlib.util.spec_from_file_location("suture_perception_launch", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_launch_file_compiles_and_defines_generate_launch_description():
    source = LAUNCH_FILE.read_text()
    tree = ast.parse(source, filename=str(LAUNCH_FILE))
    compile(tree, str(LAUNCH_FILE), "exec")
    assert "generate_launch_description" in {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    # the executable it starts is a console script of setup.py
    setup = (REPO / "setup.py").read_text()
    assert re.search(r"suture_perception_node = suture_perception\.ros\.node:main", setup)
    assert '"suture_perception_node"' in source


class Recorder:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def fake_modules():
    names = {
        "launch": ["LaunchDescription"],
        "launch.actions": ["DeclareLaunchArgument", "OpaqueFunction"],
        "launch.conditions": ["IfCondition"],
        "launch.substitutions": ["LaunchConfiguration", "PathJoinSubstitution"],
        "launch_ros.actions": ["Node"],
        "launch_ros.substitutions": ["FindPackageShare"],
        "launch_ros": [],
    }
    mods = {}
    for mod, classes in names.items():
        m = types.ModuleType(mod)
        for cls in classes:
            setattr(m, cls, type(cls, (Recorder,), {}))
        mods[mod] = m
    return mods


class FakeContext:
    def __init__(self, **configurations):
        self.launch_configurations = configurations


def _described(monkeypatch, **configurations):
    """(declared argument -> default, the Node action) with the given launch arguments."""
    for name, module in fake_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    description = load(LAUNCH_FILE).generate_launch_description()
    entities = description.args[0]
    declared = {e.args[0]: e.kwargs.get("default_value") for e in entities
                if type(e).__name__ == "DeclareLaunchArgument"}
    (opaque,) = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    context = FakeContext(**{**{k: v for k, v in declared.items() if isinstance(v, str)}, **configurations})
    (node,) = opaque.kwargs["function"](context)
    return declared, node, [e for e in entities if type(e).__name__ == "Node"]


def test_node_action_with_stand_in_launch_classes(monkeypatch):
    declared, node, _ = _described(monkeypatch)
    kw = node.kwargs
    assert (kw["package"], kw["executable"], kw["name"]) == ("suture_perception", "suture_perception_node", NODE_NAME)
    # parameters: only the params file argument, defaulting to <share>/config/params.yaml
    (params_file,) = kw["parameters"]
    assert type(params_file).__name__ == "LaunchConfiguration" and params_file.args[0] == "params_file"
    default = declared["params_file"]
    share, *rest = default.args[0]
    assert share.args[0] == "suture_perception" and rest == ["config", "params.yaml"]
    # every node topic is remappable through a declared argument whose default is the topic itself
    remapped = {topic: conf.args[0] for topic, conf in kw["remappings"]}
    assert set(remapped) == NODE_TOPICS
    assert all(declared[arg] == topic for topic, arg in remapped.items())
    # every LaunchConfiguration used is declared
    used = re.findall(r'LaunchConfiguration\("([a-z_]+)"\)', LAUNCH_FILE.read_text())
    used += re.findall(r'launch_configurations.get\("([a-z_]+)"', LAUNCH_FILE.read_text())
    assert set(used) <= set(declared)


@pytest.mark.parametrize("value, expected", [("true", True), ("False", False)])
def test_tracking_argument_overrides_only_when_given(monkeypatch, value, expected):
    _, node, _ = _described(monkeypatch, tracking=value)
    params_file, override = node.kwargs["parameters"]
    assert params_file.args[0] == "params_file" and override == {"node.tracking": expected}


def test_console_argument_adds_the_console_on_the_node_topics(monkeypatch):
    declared, node, (console,) = _described(monkeypatch)
    kw = console.kwargs
    assert (kw["executable"], kw["name"]) == ("suture_perception_console", "suture_perception_console")
    assert declared["console"] == "false"  # off unless console:=true
    condition = kw["condition"]
    assert type(condition).__name__ == "IfCondition" and condition.args[0].args[0] == "console"
    node_remaps = {topic: conf.args[0] for topic, conf in node.kwargs["remappings"]}
    assert {topic: conf.args[0] for topic, conf in kw["remappings"]} == {
        t: a for t, a in node_remaps.items() if t in ("left/image_raw", "right/image_raw", "clicks")}
    assert kw["parameters"][0].args[0] == "params_file"
    assert re.search(r"suture_perception_console = suture_perception\.ros\.console:main",
                     (REPO / "setup.py").read_text())


def test_tracking_argument_rejects_other_values(monkeypatch):
    with pytest.raises(ValueError, match="tracking"):
        _described(monkeypatch, tracking="yes please")


def test_with_real_launch_packages():
    pytest.importorskip("launch_ros")
    import launch

    description = load(LAUNCH_FILE).generate_launch_description()
    assert isinstance(description, launch.LaunchDescription)
    nodes = [e for e in description.entities if type(e).__name__ == "Node"]
    assert len(nodes) == 1  # the console (behind console:=true); the node is built by the OpaqueFunction

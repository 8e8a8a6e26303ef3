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


"""The package's layers, checked on the import statements of every module (AST, nothing is imported).

The core (``geometry``, ``left``, ``stereo``, ``pipeline`` and the top-level modules) never imports rclpy, a ROS
message package or the adapters (``ros``, ``tools``); ``geometry`` imports none of ``left``, ``stereo`` and
``pipeline``; ``left`` imports neither ``stereo`` nor ``pipeline``; ``stereo`` does not import ``pipeline``.
``synth.cli`` writes bags (``ros.bag_write``) and counts as an adapter.
"""
from __future__ import annotations

import ast
from pathlib import Path

PKG = "suture_perception"
ROOT = Path(__file__).resolve().parent.parent / PKG
#: the ROS client library and message packages the core must not import (``ament_index_python``, a file
#: lookup, is allowed: ``params`` finds config/ with it)
ROS_MODULES = ("rclpy", "rosbag2_py", "builtin_interfaces", "sensor_msgs", "geometry_msgs", "nav_msgs", "std_msgs",
               "std_srvs", "visualization_msgs", "diagnostic_msgs", "stereo_msgs", "tf2_msgs", "rosidl_runtime_py",
               "rclpy_message_converter")
ADAPTERS = ("ros", "tools")
ADAPTER_MODULES = ("synth.cli",)
#: layer -> the layers it must not import
FORBIDDEN = {"geometry": ("left", "stereo", "pipeline"), "left": ("stereo", "pipeline"), "stereo": ("pipeline",)}


def module_imports(name: str, source: str) -> list[tuple[int, str]]:
    """(line, absolute name) of every import in the module ``name`` (dotted, under ``PKG``), at any depth; for
    ``from M import x`` the name is ``M.x`` (``x`` may be a module of the package ``M``)."""
    package = name.split(".")[:-1]
    if name.endswith(".__init__"):
        package = name.split(".")[:-1]
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)] if node.level > 1 else package
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # ``from pkg import sub``: each name may itself be a module
            out += [(node.lineno, f"{mod}.{a.name}") for a in node.names]
    return out


def violations(modules: dict[str, str]) -> list[str]:
    """Layering violations of ``modules`` (dotted name under ``PKG`` -> source), one line each."""
    found = []
    for name, source in sorted(modules.items()):
        layer = name.split(".")[1] if name.count(".") >= 2 else ""
        adapter = layer in ADAPTERS or any(name == f"{PKG}.{m}" for m in ADAPTER_MODULES)
        for line, mod in module_imports(name, source):
            top = mod.split(".")[0]
            parts = mod.split(".")
            target = parts[1] if top == PKG and len(parts) > 1 else ""
            where = f"{name}:{line} imports {mod.rsplit('.', 1)[0] if mod.startswith(PKG + '.') else mod}"
            if not adapter and (top in ROS_MODULES or (top == PKG and target in ADAPTERS)):
                found.append(f"{where} (the core must not import ROS or the adapters)")
            if top == PKG and target in FORBIDDEN.get(layer, ()):
                found.append(f"{where} ({layer}/ must not import {target}/)")
    return sorted(set(found))


def package_modules(root: Path = ROOT) -> dict[str, str]:
    return {".".join((PKG, *p.relative_to(root).with_suffix("").parts)): p.read_text(encoding="utf-8")
            for p in root.rglob("*.py")}


def test_package_follows_its_layers():
    modules = package_modules()
    assert f"{PKG}.pipeline.detect" in modules and f"{PKG}.ros.node" in modules
    assert violations(modules) == []


def test_each_rule_catches_a_bad_import():
    bad = {
        f"{PKG}.geometry.camera": "from ..left.ccic import arc_length\n",
        f"{PKG}.left.keypoints": "def f():\n    from ..stereo import ipdic\n",
        f"{PKG}.stereo.ipdic": "from suture_perception.pipeline.results import LeftDetection\n",
        f"{PKG}.pipeline.detect": "import rclpy\n",
        f"{PKG}.params": "from .ros import node\n",
        f"{PKG}.left.ccic": "from sensor_msgs.msg import Image\n",
        f"{PKG}.stereo.verify": "from .. import tools\n",
    }
    found = violations(bad)
    assert len(found) == len(bad), found
    for name in bad:
        assert any(v.startswith(name + ":") for v in found), name


def test_adapters_and_allowed_directions_pass():
    good = {
        f"{PKG}.ros.node": "import rclpy\nfrom ..pipeline.detect import detect\nfrom ..tools.overlay import x\n",
        f"{PKG}.tools.cli": "from ..ros import replay\n",
        f"{PKG}.pipeline.detect": "from ..stereo import ipdic\nfrom ..left import ccic\nfrom ..geometry import pose\n",
        f"{PKG}.stereo.ipdic": "from ..left.keypoints import x\nfrom ..geometry.rings import Rings\n",
        f"{PKG}.left.ccic": "from ..geometry.polyline import arc_length\nfrom ..errors import InputError\n",
        f"{PKG}.synth.cli": "from ..ros.bag_write import write_stereo_bag\n",
    }
    assert violations(good) == []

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

"""Parameter files: the installed ``config/`` folder, ROS params-file YAML, and the loaders of the node's and
the console's validated parameters (defaults of ``config/params.yaml``, then the user's overrides)."""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any, Mapping

from ..errors import InputError
from ..yaml_io import read_yaml
from .schema import CONSOLE_NODE_NAME, CONSOLE_SCHEMA, NODE_NAME
from .values import Params, Section, coerce, make_section, validate_flat


def _share_dirs() -> list[Path]:
    dirs: list[Path] = []
    try:  # a sourced ROS workspace
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory(NODE_NAME)))
    except Exception:  # noqa: BLE001 - not installed through colcon / no ament index
        pass
    dirs.append(Path(sys.prefix) / "share" / NODE_NAME)
    dirs.append(Path(__file__).resolve().parents[2])  # source checkout / editable install
    return dirs


def config_path(name: str) -> Path:
    """Path of an installed file of ``config/`` (params.yaml, fastdds_shm.xml, ...)."""
    for d in _share_dirs():
        p = d / "config" / name
        if p.is_file():
            return p
    raise InputError(f"config file {name!r} not found in {[str(d) for d in _share_dirs()]}")


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def read_yaml_overrides(path: str | os.PathLike, node_name: str = NODE_NAME) -> dict[str, Any]:
    """Flat ``{dotted: value}`` from a params YAML (ROS format or a bare section tree)."""
    doc = read_yaml(path, "parameter file")
    if not isinstance(doc, Mapping):
        raise InputError(f"parameter file {path} must hold a mapping")
    for node_key in (node_name, f"/{node_name}", f"/**/{node_name}", "/**"):
        if isinstance(doc.get(node_key), Mapping) and "ros__parameters" in doc[node_key]:
            doc = doc[node_key]["ros__parameters"]
            break
    if not isinstance(doc, Mapping):
        raise InputError(f"parameter file {path}: ros__parameters must be a mapping")
    return _flatten(doc)


def load_params(path: str | os.PathLike | None = None) -> Params:
    """Defaults from the installed ``config/params.yaml``, then overrides from ``path``.

    ``path`` may hold any subset of parameters; unknown names or out-of-range values
    raise ``InputError`` with a one-line message.
    """
    flat = read_yaml_overrides(config_path("params.yaml"))
    if path is not None:
        flat.update(read_yaml_overrides(path))
    return Params(validate_flat(flat))


def load_console_params(path: str | os.PathLike | None = None) -> Section:
    """The console's ``console`` section: defaults of ``config/params.yaml`` (under
    ``CONSOLE_NODE_NAME``), then overrides from ``path``, checked against ``CONSOLE_SCHEMA``."""
    flat = read_yaml_overrides(config_path("params.yaml"), CONSOLE_NODE_NAME)
    if path is not None:
        flat.update(read_yaml_overrides(path, CONSOLE_NODE_NAME))
    values = {k: coerce(k, v, CONSOLE_SCHEMA) for k, v in flat.items()}
    missing = [f"console.{n}" for n in CONSOLE_SCHEMA["console"] if f"console.{n}" not in values]
    if missing:
        raise InputError(f"missing parameters: {', '.join(missing)}")
    return make_section("console", {k.partition(".")[2]: v for k, v in values.items()}, CONSOLE_SCHEMA)

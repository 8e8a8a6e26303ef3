"""All algorithm parameters in one place.

This module holds the *schema* (name, type, valid range, description); the default
*values* live only in ``config/params.yaml`` (ROS 2 ``suture_perception: ros__parameters:``
format, one nested mapping per section). ``load_params()`` reads that file, checks
every value against the schema and returns a frozen ``Params`` tree. The node declares
every entry of ``SCHEMA`` as a ROS parameter (dotted names, e.g. ``ccic.eta_1``).

To add a parameter: add a ``Spec`` to the right section of ``SCHEMA`` and its value to
``config/params.yaml``. Nothing else.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import yaml

from .errors import InputError

NODE_NAME = "suture_perception"


@dataclass(frozen=True)
class Spec:
    """One parameter: python type (int, float, bool, str), inclusive range, description."""

    type: type
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] | None = None


# Section -> name -> Spec. Paper symbols keep their paper names (eta_1, p_1, ...).
SCHEMA: dict[str, dict[str, Spec]] = {
    "binarize": {},
    "contour": {
        "max_iterations": Spec(int, "Layer 3: cap on layer-2 repetitions (Alg. 2 step 3).", 1, 1000),
    },
    "ccic": {
        "eta_1": Spec(int, "Eq. 5: contour sampling step for the angle change (paper: 8).", 2, 64),
        "p_1": Spec(float, "Eq. 6: weight of the end-to-end width d_1 (px).", 1e-3, 1e4),
        "p_2": Spec(float, "Eq. 6: weight of the tip-to-click distance d_2 (1/px).", 0.0, 1e3),
        "p_3": Spec(float, "Eq. 6: weight of 1/n, n = contour element count.", 0.0, 1e6),
        "roi_size": Spec(int, "Side of the square RoI around the tip click (px).", 16, 2048),
    },
    "keypoints": {
        "eta_2": Spec(int, "Key point spacing in contour elements (paper: 25).", 2, 500),
        "roi_size": Spec(int, "Side of the square RoI of Algorithms 3 and 4 (px).", 8, 1024),
    },
    "ipdic": {},
    "reconstruction": {},
    "node": {},
}


def _share_dirs() -> list[Path]:
    dirs: list[Path] = []
    try:  # a sourced ROS workspace
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory(NODE_NAME)))
    except Exception:  # noqa: BLE001 - not installed through colcon / no ament index
        pass
    dirs.append(Path(sys.prefix) / "share" / NODE_NAME)
    dirs.append(Path(__file__).resolve().parent.parent)  # source checkout / editable install
    return dirs


def config_path(name: str) -> Path:
    """Path of an installed file of ``config/`` (params.yaml, fastdds_shm.xml, ...)."""
    for d in _share_dirs():
        p = d / "config" / name
        if p.is_file():
            return p
    raise InputError(f"config file {name!r} not found in {[str(d) for d in _share_dirs()]}")


class Section(Mapping[str, Any]):
    """Read-only attribute/mapping view of one parameter section."""

    def __init__(self, name: str, values: Mapping[str, Any]):
        self._name = name
        self._values = MappingProxyType(dict(values))

    def __getattr__(self, key: str) -> Any:
        try:
            return self._values[key]
        except KeyError:
            raise AttributeError(f"no parameter {self._name}.{key}") from None

    def __getitem__(self, key: str) -> Any:
        return self._values[key]

    def __iter__(self):
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __repr__(self) -> str:
        return f"Section({self._name}, {dict(self._values)})"


class Params:
    """Validated parameter tree: ``params.ccic.eta_1``; immutable, use ``replace()``."""

    def __init__(self, flat: Mapping[str, Any]):
        sections: dict[str, dict[str, Any]] = {s: {} for s in SCHEMA}
        for key, value in flat.items():
            sec, _, name = key.partition(".")
            sections[sec][name] = value
        self._sections = {s: Section(s, v) for s, v in sections.items()}

    def __getattr__(self, key: str) -> Section:
        try:
            return self.__dict__["_sections"][key]
        except KeyError:
            raise AttributeError(f"no parameter section {key}") from None

    def flat(self) -> dict[str, Any]:
        """``{"ccic.eta_1": 8, ...}`` for every parameter."""
        return {f"{s}.{k}": v for s, sec in self._sections.items() for k, v in sec.items()}

    def replace(self, **changes: Any) -> "Params":
        """New tree with ``changes`` (dotted keys given with ``__``: ``ccic__eta_1=9``)."""
        flat = self.flat()
        for key, value in changes.items():
            flat[key.replace("__", ".", 1)] = value
        return Params(validate_flat(flat))

    def __repr__(self) -> str:
        return f"Params({self.flat()})"


def coerce(key: str, value: Any) -> Any:
    """Check one dotted parameter against ``SCHEMA``; return it as the right type."""
    sec, _, name = key.partition(".")
    spec = SCHEMA.get(sec, {}).get(name)
    if spec is None:
        raise InputError(f"unknown parameter {key!r}")
    if spec.type is bool:
        if not isinstance(value, bool):
            raise InputError(f"parameter {key} must be true/false, got {value!r}")
        return value
    if spec.type is str:
        if not isinstance(value, str) or (spec.choices and value not in spec.choices):
            raise InputError(f"parameter {key} must be one of {spec.choices}, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"parameter {key} must be a number, got {value!r}")
    if spec.type is int:
        if float(value) != int(value):
            raise InputError(f"parameter {key} must be an integer, got {value!r}")
        value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise InputError(f"parameter {key} must be finite, got {value!r}")
    if (spec.lo is not None and value < spec.lo) or (spec.hi is not None and value > spec.hi):
        raise InputError(f"parameter {key}={value} outside [{spec.lo}, {spec.hi}]")
    return value


def validate_flat(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Coerce every entry and require every parameter of ``SCHEMA`` to be present."""
    out = {k: coerce(k, v) for k, v in flat.items()}
    missing = [f"{s}.{n}" for s, names in SCHEMA.items() for n in names if f"{s}.{n}" not in out]
    if missing:
        raise InputError(f"missing parameters: {', '.join(missing)}")
    return out


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def read_yaml_overrides(path: str | os.PathLike) -> dict[str, Any]:
    """Flat ``{dotted: value}`` from a params YAML (ROS format or a bare section tree)."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh)
    except OSError as exc:
        raise InputError(f"cannot read parameter file {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise InputError(f"parameter file {path} is not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(doc, Mapping):
        raise InputError(f"parameter file {path} must hold a mapping")
    for node_key in (NODE_NAME, f"/{NODE_NAME}", "/**"):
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

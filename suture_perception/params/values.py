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

"""Validated parameter values: ``coerce`` checks one value against the schema, ``Params`` is the frozen tree
of every parameter (``params.ccic.eta_1``), ``Section`` one section of it."""
from __future__ import annotations

import math
from types import MappingProxyType
from typing import Any, Mapping

from ..errors import InputError
from .schema import SCHEMA, Spec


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


def coerce(key: str, value: Any, schema: Mapping[str, Mapping[str, Spec]] = SCHEMA) -> Any:
    """Check one dotted parameter against ``schema``; return it as the right type."""
    sec, _, name = key.partition(".")
    spec = schema.get(sec, {}).get(name)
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

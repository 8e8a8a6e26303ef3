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
of every parameter (``params.ccic.eta_1``); each section of it is a typed, frozen stage config (``Section``)."""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, ClassVar, Mapping

from ..errors import InputError
from .schema import CONSOLE_SCHEMA, SCHEMA, Spec


CONFIGS_MODULE = __name__.rpartition(".")[0] + ".configs"  # where the config classes are named (and pickled)


class Section(Mapping[str, Any]):
    """Base of the typed, frozen stage configs (``BinarizeConfig``, ``IpdicConfig``, ...): one dataclass per
    schema section, its fields the section's parameters with their types. Read as attributes
    (``cfg.eta_1``) or as a read-only mapping (``cfg["eta_1"]``, ``dict(cfg)``)."""

    section: ClassVar[str] = ""

    def __getitem__(self, key: str) -> Any:
        if key not in self.__dataclass_fields__:
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self):
        return iter(self.__dataclass_fields__)

    def __len__(self) -> int:
        return len(self.__dataclass_fields__)


def config_class(name: str, schema: Mapping[str, Mapping[str, Spec]] = SCHEMA) -> type:
    """The frozen dataclass of section ``name`` of ``schema`` (``SCHEMA`` or ``CONSOLE_SCHEMA``), named
    ``<Name>Config`` in ``params.configs``; its docstring lists each field's meaning."""
    return _config_class(name, schema is CONSOLE_SCHEMA)


@functools.lru_cache(maxsize=None)
def _config_class(name: str, console: bool) -> type:
    schema = CONSOLE_SCHEMA if console else SCHEMA
    specs = schema[name]
    doc = f"The ``{name}`` parameters, typed and frozen.\n\n" + "\n".join(
        f"``{key}`` ({spec.type.__name__}): {spec.description}" for key, spec in specs.items())
    cls_name = "".join(part.title() for part in name.split("_")) + "Config"
    namespace = {"__doc__": doc, "section": name, "__module__": CONFIGS_MODULE}
    return dataclasses.make_dataclass(cls_name, [(key, spec.type) for key, spec in specs.items()], bases=(Section,),
                                      frozen=True, namespace=namespace)


def make_section(name: str, values: Mapping[str, Any], schema: Mapping[str, Mapping[str, Spec]] = SCHEMA
                 ) -> Section:
    """The typed config of section ``name`` holding ``values`` (already coerced, every parameter present)."""
    return config_class(name, schema)(**values)


class Params:
    """Validated parameter tree: ``params.ccic`` is the frozen ``CcicConfig``, ``params.ccic.eta_1`` one value;
    immutable, use ``replace()``."""

    def __init__(self, flat: Mapping[str, Any]):
        sections: dict[str, dict[str, Any]] = {s: {} for s in SCHEMA}
        for key, value in flat.items():
            sec, _, name = key.partition(".")
            sections[sec][name] = value
        self._sections = {s: make_section(s, v) for s, v in sections.items()}

    @classmethod
    def _of(cls, sections: Mapping[str, Section]) -> "Params":
        tree = cls.__new__(cls)
        tree._sections = dict(sections)
        return tree

    def __getattr__(self, key: str) -> Section:
        try:
            return self.__dict__["_sections"][key]
        except KeyError:
            raise AttributeError(f"no parameter section {key}") from None

    def flat(self) -> dict[str, Any]:
        """``{"ccic.eta_1": 8, ...}`` for every parameter."""
        return {f"{s}.{k}": v for s, sec in self._sections.items() for k, v in sec.items()}

    def replace(self, **changes: Any) -> "Params":
        """New tree with ``changes`` (dotted keys given with ``__``: ``ccic__eta_1=9``); only the changed values
        are validated, the other sections are shared."""
        by_section: dict[str, dict[str, Any]] = {}
        for key, value in changes.items():
            dotted = key.replace("__", ".", 1)
            sec, _, name = dotted.partition(".")
            by_section.setdefault(sec, {})[name] = coerce(dotted, value)
        sections = dict(self._sections)
        for sec, values in by_section.items():
            sections[sec] = dataclasses.replace(sections[sec], **values)
        return Params._of(sections)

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

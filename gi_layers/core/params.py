"""Pass parameters, presets, and the user's settings that override them.

Each pass declares its parameters (with defaults, ranges and a one-line doc) and its
presets (low / medium / high / ultra). A request's settings are flat keys
``"<pass>.<parameter>"`` plus ``"<pass>.preset"`` and the shared ``"ao_distance"``;
they come from the CLI (``--set key=value``, ``--preset``) or the Python API. Every
key and value is checked before any work starts.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, fields
from typing import Mapping

from .errors import GILayersError

PRESET_NAMES = ("low", "medium", "high", "ultra")
DEFAULT_PRESET = "medium"  # what a pass runs at when no preset is set
SHARED = {"ao_distance": "AO radius in scene units (default: the world's AO distance, as Cycles)"}


@dataclass(frozen=True)
class Param:
    default: float | int | bool | str
    minimum: float | None = None
    maximum: float | None = None
    doc: str = ""
    choices: tuple | None = None  # when only some values make sense (e.g. resolutions)

    def parse(self, key: str, value) -> float | int | bool | str:
        """Convert a CLI string (or a Python value) to this parameter's type, checked."""
        kind = type(self.default)
        try:
            if kind is str:
                if not isinstance(value, str):
                    raise ValueError(value)
                result = value
            elif kind is bool:
                if isinstance(value, str):
                    if value.lower() not in ("1", "0", "true", "false", "on", "off", "yes", "no"):
                        raise ValueError(value)
                    value = value.lower() in ("1", "true", "on", "yes")
                result = bool(value)
            elif kind is int:
                result = int(value) if not isinstance(value, float) or value.is_integer() else None
                if result is None:
                    raise ValueError(value)
            else:
                result = float(value)
        except (TypeError, ValueError):
            raise GILayersError(f"{key}: expected {kind.__name__}, got {value!r}") from None
        if kind not in (bool, str):
            if not (result == result) or result in (float("inf"), float("-inf")):
                raise GILayersError(f"{key}: expected a finite number, got {value!r}")
            if self.minimum is not None and result < self.minimum:
                raise GILayersError(f"{key}: {result} is below the minimum {self.minimum}")
            if self.maximum is not None and result > self.maximum:
                raise GILayersError(f"{key}: {result} is above the maximum {self.maximum}")
        if self.choices is not None and result not in self.choices:
            raise GILayersError(f"{key}: {result} is not one of {', '.join(map(str, self.choices))}")
        return result


@dataclass(frozen=True)
class PassSettings:
    """A pass' parameter values as typed, read-only fields, made once per frame.

    Subclasses name each parameter as a field with its type and no default: the
    defaults, ranges and presets stay in the pass' ``Param`` declarations, which the
    CLI, the panel and ``--set`` read, and ``check`` keeps the two in step.
    """

    @classmethod
    def from_values(cls, values: Mapping[str, object]):
        """From ``resolve``'s values, each converted to its field's type (a preset may
        write 2 for a float parameter)."""
        types = typing.get_type_hints(cls)
        return cls(**{f.name: types[f.name](values[f.name]) for f in fields(cls)})

    @classmethod
    def check(cls, pass_name: str, parameters: Mapping[str, Param]) -> None:
        """Refuse fields that are not exactly ``parameters``, typed as their defaults."""
        types = typing.get_type_hints(cls)
        declared = {f.name: types[f.name].__name__ for f in fields(cls)}
        expected = {name: type(p.default).__name__ for name, p in parameters.items()}
        if declared != expected:
            raise ValueError(f"pass {pass_name}: {cls.__name__} has fields {declared}, its parameters are {expected}")


def preset_name(pass_name: str, settings: Mapping[str, object]) -> str:
    """The preset ``pass_name`` runs at under ``settings``: ``<pass>.preset``, else
    ``preset``, else ``DEFAULT_PRESET``."""
    return str(settings.get(f"{pass_name}.preset", settings.get("preset", DEFAULT_PRESET)))


def resolve(pass_name: str, parameters: Mapping[str, Param], presets: Mapping[str, dict],
            settings: Mapping[str, object]) -> dict:
    """Values of one pass: defaults, then its preset (``preset_name``), then explicit
    ``<pass>.<name>`` settings."""
    preset = preset_name(pass_name, settings)
    values = {name: p.default for name, p in parameters.items()}
    if presets:
        if preset not in presets:
            raise GILayersError(f"{pass_name}: unknown preset {preset!r}; choose from {', '.join(presets)}")
        values.update(presets[preset])
    for name, param in parameters.items():
        key = f"{pass_name}.{name}"
        if key in settings:
            values[name] = param.parse(key, settings[key])
    return values


def validate(settings: Mapping[str, object], passes) -> dict:
    """Check every key against the passes' parameters; returns the parsed settings."""
    known = {}
    for p in passes:
        for name, param in p.parameters.items():
            known[f"{p.name}.{name}"] = param
    preset_keys = {f"{p.name}.preset" for p in passes if p.presets} | {"preset"}
    parsed = {}
    for key, value in settings.items():
        if key == "ao_distance":
            parsed[key] = Param(1.0, minimum=1e-30).parse(key, value)
            continue
        if key in preset_keys:
            if value not in PRESET_NAMES:
                raise GILayersError(f"{key}: unknown preset {value!r}; choose from {', '.join(PRESET_NAMES)}")
            parsed[key] = value
            continue
        if key not in known:
            raise GILayersError(f"unknown setting {key!r}; known: {', '.join(sorted([*known, *preset_keys, *SHARED]))}")
        parsed[key] = known[key].parse(key, value)
    return parsed


def describe_settings(passes):
    """(key, description) of every setting, for ``gilayers settings``."""
    yield "ao_distance", SHARED["ao_distance"]
    yield "preset", f"preset of every method: {' / '.join(PRESET_NAMES)} (default medium)"
    for p in passes:
        for name, param in p.parameters.items():
            by_preset = ", ".join(f"{k} {v[name]}" for k, v in p.presets.items() if name in v)
            bounds = f"[{param.minimum}, {param.maximum}]" if param.minimum is not None else ""
            if param.choices:
                bounds = "{" + ", ".join(map(str, param.choices)) + "}"
            yield f"{p.name}.{name}", f"{param.doc} (default {param.default}{'; ' + by_preset if by_preset else ''}) {bounds}".rstrip()

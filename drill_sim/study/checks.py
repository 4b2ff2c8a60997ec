"""The checks a study spec's values pass (shared by :mod:`drill_sim.study.spec` and the
tasks' own keys in :mod:`drill_sim.study.tasks`): each raises :class:`SpecError` with one
line naming the key and the value."""

from __future__ import annotations

import math
from typing import Any

from drill_sim.model.parameters import PARAMETERS

#: the non-parameter axis: the motor voltage, V
VOLTAGE = "u"


class SpecError(ValueError):
    """A study spec is unusable; the one-line message names the key and the value."""


def _mapping(value: Any, key: str, keys: tuple[str, ...] | None = None) -> dict:
    if not isinstance(value, dict):
        raise SpecError(f"{key}: expected a mapping, got {value!r}")
    if keys is not None:
        unknown = [k for k in value if k not in keys]
        if unknown:
            raise SpecError(f"{key}.{unknown[0]}: unknown key (known: {', '.join(keys)})")
    return value


def number(value: Any, key: str, *, positive: bool = False, nonneg: bool = False) -> float:
    """``value`` as a finite float; SpecError naming ``key`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f"{key} = {value!r}: expected a number")
    v = float(value)
    if not math.isfinite(v):
        raise SpecError(f"{key} = {value!r}: must be finite")
    if positive and v <= 0:
        raise SpecError(f"{key} = {value!r}: must be > 0")
    if nonneg and v < 0:
        raise SpecError(f"{key} = {value!r}: must be >= 0")
    return v


def integer(value: Any, key: str, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise SpecError(f"{key} = {value!r}: expected a whole number >= {minimum}")
    return value


def number_list(value: Any, key: str, **kw) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)):
        raise SpecError(f"{key} = {value!r}: expected a list of numbers")
    if not value:
        raise SpecError(f"{key}: empty list")
    return tuple(number(v, f"{key}[{i}]", **kw) for i, v in enumerate(value))


def float_parameter(name: Any, key: str, allow_voltage: bool = False) -> str:
    """A rig parameter that takes a number (or ``u``); SpecError naming ``key``."""
    if allow_voltage and name == VOLTAGE:
        return name
    if not isinstance(name, str) or name not in PARAMETERS or \
            PARAMETERS[name].kind != "float":
        known = [n for n, i in PARAMETERS.items() if i.kind == "float"]
        extra = "u (the voltage), " if allow_voltage else ""
        raise SpecError(f"{key}: unknown parameter {name!r} (valid: {extra}"
                        f"{', '.join(known)})")
    return name


__all__ = ["VOLTAGE", "SpecError", "number", "integer", "number_list", "float_parameter"]

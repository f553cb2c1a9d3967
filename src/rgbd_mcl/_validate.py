"""Value checks for the configuration dataclasses (FilterConfig, MotionNoise, SensorModel, ...), so a
value from a JSON file or a ``key=value`` option is refused with its field's name instead of failing deep
in a kernel (a string radius, a boolean "maybe", a NaN sigma)."""

from __future__ import annotations

import dataclasses
import math
import numbers
import re
from typing import Any

from rgbd_mcl.errors import ConfigError


def shown(key: Any, limit: int = 200) -> str:
    """A user's key as a message shows it: itself, or its repr when it holds a newline or another
    character that does not print (a message stays one line); past ``limit`` characters, cut."""
    text = str(key)
    text = text if len(text) <= limit else text[:limit] + "..."
    return text if text.isprintable() else repr(text)


def check_field_types(instance: Any, what: str) -> None:
    """Each field of a dataclass ``instance`` whose default is a bool, int, float or str must hold that
    type (ints count as floats, bools as neither); floats must be finite."""
    for f in dataclasses.fields(instance):
        default = f.default
        if default is dataclasses.MISSING or type(default) not in (bool, int, float, str):
            continue
        value = getattr(instance, f.name)
        kind = type(default)
        if kind is bool:
            ok, expected = isinstance(value, bool), "true or false"
        elif kind is int:
            ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
            expected = "a whole number"
        elif kind is float:
            ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
            expected = "a finite number"
        else:
            ok, expected = isinstance(value, str), "a string"
        if not ok:
            raise ConfigError(f"{what}.{f.name}: expected {expected}, got {value!r}")


def check_range(what: str, value: float, low: float | None = None, high: float | None = None,
                *, open_low: bool = False, why: str = "") -> None:
    """``low <= value <= high`` (``low < value`` with ``open_low``), or a ConfigError naming ``what`` (and
    ``why`` the bounds are where they are, when they come from elsewhere)."""
    below = low is not None and (value <= low if open_low else value < low)
    if below or (high is not None and value > high):
        span = "" if low is None else f"{'>' if open_low else '>='} {low:g}"
        span += "" if high is None else (" and " if span else "") + f"<= {high:g}"
        raise ConfigError(f"{what}: expected a value {span}{why}, got {value!r}")


_DECIMAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?(?:nan|inf|infinity)",
                      re.IGNORECASE)
_WHOLE = re.compile(r"[+-]?[0-9]+")


def decimal(word: str) -> float:
    """A number as text files and command lines write it (12, -1.5, .5, 2e-3, nan, inf): Python's float()
    also takes '1_05.3' (105.3), non-ASCII digits and padding, which no file format writes; ValueError."""
    if _DECIMAL.fullmatch(word) is None:
        raise ValueError(f"{word!r:.40} is not a decimal number")
    return float(word)


def whole_number(word: str) -> int:
    """A whole number in ASCII digits, with an optional sign (int() also takes '1_0' and padding); ValueError."""
    if _WHOLE.fullmatch(word) is None:
        raise ValueError(f"{word!r:.40} is not a whole number")
    return int(word)


def decimals(text: str) -> list[float]:
    """Numbers separated by commas and/or spaces ("1, 2 3"), each as decimal() reads it; ValueError."""
    return [decimal(word) for word in text.replace(",", " ").split()]

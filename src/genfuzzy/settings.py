"""Settings: the one source of every setting's default, range and scenario-file key.

A config dataclass declares each setting with :func:`setting` and calls :func:`validate` in its
``__post_init__``, so a Python user and a scenario file get the same checks and the same
``ValueError`` messages, each naming the setting as a scenario file spells it (``detect.ratio``)
and its allowed range. :func:`setting_rows` lists them for the documentation.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields

__all__ = ["Range", "check_number", "setting", "validate", "setting_rows"]


def check_number(key: str, value, *, low=None, high=None, low_open=False, integer=False, allow_none=False):
    """Return ``value`` if it is a finite number (an integer if ``integer``) within the bounds,
    else raise ``ValueError`` naming ``key`` and the allowed range."""
    if value is None and allow_none:
        return None
    ok_type = (int,) if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, ok_type):
        kind = "an integer" if integer else "a number"
        raise ValueError(f"{key} must be {kind}, got {value!r}")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an integer beyond float range (valid TOML)
        finite = False
    if not finite:
        raise ValueError(
            f"{key} must be a finite number"
            + (f" <= {high}" if high is not None else "")
            + f", got {value!r:.40}"
        )
    if low is not None and (value < low or (low_open and value == low)):
        bound = f"> {low}" if low_open else f">= {low}"
        raise ValueError(
            f"{key} must be {bound}" + (f" and <= {high}" if high is not None else "") + f", got {value!r}"
        )
    if high is not None and value > high:
        raise ValueError(f"{key} must be <= {high}, got {value!r}")
    return value


@dataclass(frozen=True)
class Range:
    """What a setting accepts: a number in [low, high] (``low_open``: low excluded), an integer,
    None too (``allow_none``), one of ``choices``, or a boolean; ``key`` overrides the name a
    scenario file uses (default: the field's name under its table)."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    integer: bool = False
    allow_none: bool = False
    choices: tuple | None = None
    boolean: bool = False
    key: str | None = None
    unit: str = ""
    doc: str = ""

    def check(self, key: str, value):
        """The value to store (a float setting given as an int becomes a float), or ValueError."""
        if self.choices is not None:
            if value not in self.choices:
                raise ValueError(f"{key} must be one of {self.choices}, got {value!r}")
            return value
        if self.boolean:
            if not isinstance(value, bool):
                raise ValueError(f"{key} must be true or false, got {value!r}")
            return value
        value = check_number(
            key,
            value,
            low=self.low,
            high=self.high,
            low_open=self.low_open,
            integer=self.integer,
            allow_none=self.allow_none,
        )
        if value is not None and not self.integer and not isinstance(value, float):
            value = float(value)
        return value

    def text(self) -> str:
        """The allowed values as text (for the documentation)."""
        if self.choices is not None:
            return " | ".join(repr(c) for c in self.choices)
        if self.boolean:
            return "true | false"
        kind = "integer" if self.integer else "number"
        lo = "" if self.low is None else (f"> {self.low:g}" if self.low_open else f">= {self.low:g}")
        hi = "" if self.high is None else f"<= {self.high:g}"
        both = ", ".join(b for b in (lo, hi) if b)
        return f"{kind} {both}".strip() + (" or none" if self.allow_none else "")


def setting(default=MISSING, *, default_factory=MISSING, **limits):
    """A dataclass field with its :class:`Range` in the metadata (see :func:`validate`)."""
    meta = {"setting": Range(**limits)}
    if default_factory is not MISSING:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)


def validate(obj, prefix: str = "") -> None:
    """Check every :func:`setting` field of the (frozen) dataclass ``obj``; the messages name a
    field ``prefix + name`` (or its ``key``)."""
    for f in fields(obj):
        rng = f.metadata.get("setting")
        if rng is None:
            continue
        value = rng.check(rng.key or prefix + f.name, getattr(obj, f.name))
        if value is not getattr(obj, f.name):
            object.__setattr__(obj, f.name, value)


def setting_rows(cls, prefix: str = "") -> list[dict]:
    """One dict per :func:`setting` field of ``cls``: key, default, range (text), unit, doc."""
    rows = []
    for f in fields(cls):
        rng = f.metadata.get("setting")
        if rng is None:
            continue
        default = f.default if f.default is not MISSING else f.default_factory()
        rows.append(
            {
                "key": rng.key or prefix + f.name,
                "default": default,
                "range": rng.text(),
                "unit": rng.unit,
                "doc": rng.doc,
            }
        )
    return rows

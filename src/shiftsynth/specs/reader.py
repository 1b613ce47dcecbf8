"""Typed access to a parsed TOML document with ``file:line`` error messages.

The :class:`Reader` wraps the dictionary ``tomllib`` returns together with the
key positions from :mod:`shiftsynth.specs.locate`. Every accessor validates
type, shape and finiteness and raises :class:`~shiftsynth.errors.SpecError`
naming the file, the line and the dotted key.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from shiftsynth.errors import SpecError, SpecNameError

__all__ = ["Reader"]

_MISSING = object()


class Reader:
    """Validated views into a TOML document.

    Parameters
    ----------
    path : str
        File name used in messages.
    data : dict
        The parsed document.
    positions : dict of str to (int, int)
        Key positions from :func:`~shiftsynth.specs.locate.key_positions`.
    """

    def __init__(self, path: str, data: dict, positions: dict) -> None:
        self.path = path
        self.data = data
        self.positions = positions

    # -- locations -------------------------------------------------------------
    def line_of(self, key: str) -> int | None:
        """Return the line of ``key`` or of its closest enclosing table."""
        parts = key.split(".")
        while parts:
            pos = self.positions.get(".".join(parts))
            if pos:
                return pos[0]
            parts.pop()
        return None

    def error(self, key: str, message: str, cls=SpecError) -> SpecError:
        """Build an error located at ``key``."""
        pos = self.positions.get(key)
        line = pos[0] if pos else self.line_of(key)
        return cls(message, path=self.path, line=line, column=None, key=key)

    # -- raw access -------------------------------------------------------------
    def raw(self, key: str, default=_MISSING):
        """Return the raw value at a dotted key (``default`` when absent)."""
        node = self.data
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                if default is _MISSING:
                    raise self.error(key, "required key is missing")
                return default
            node = node[part]
        return node

    def has(self, key: str) -> bool:
        """Return True when ``key`` is present."""
        return self.raw(key, None) is not None

    def check_keys(self, key: str, allowed: Iterable[str]) -> None:
        """Refuse unknown keys inside the table at ``key``."""
        table = self.raw(key, {}) if key else self.data
        if not isinstance(table, dict):
            raise self.error(key, f"must be a table; got {_kind(table)}")
        allowed = tuple(allowed)
        for name in table:
            if name not in allowed:
                full = f"{key}.{name}" if key else name
                where = f"[{key}]" if key else "the top level"
                raise self.error(
                    full,
                    f"unknown key {name!r}; allowed keys in {where} are: " + ", ".join(allowed),
                )

    # -- typed access -----------------------------------------------------------
    def string(self, key: str, default=_MISSING, choices: Iterable[str] | None = None) -> str:
        """Return a string, optionally one of ``choices``."""
        value = self.raw(key, default)
        if value is default and default is not _MISSING:
            return value
        if not isinstance(value, str):
            raise self.error(key, f"must be a string; got {_kind(value)}")
        if choices is not None:
            choices = tuple(choices)
            if value not in choices:
                opts = ", ".join(repr(c) for c in choices)
                raise self.error(key, f"must be one of {opts}; got {value!r}")
        return value

    def number(
        self,
        key: str,
        default=_MISSING,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        integer: bool = False,
    ):
        """Return a finite number (int when ``integer``)."""
        value = self.raw(key, default)
        if value is default and default is not _MISSING:
            return value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"must be a number; got {_kind(value)}")
        if integer and not isinstance(value, int):
            raise self.error(key, f"must be an integer; got {value!r}")
        if not math.isfinite(value):
            raise self.error(key, f"must be finite; got {value!r}")
        if positive and value <= 0:
            raise self.error(key, f"must be > 0; got {value!r}")
        if nonnegative and value < 0:
            raise self.error(key, f"must be >= 0; got {value!r}")
        return value

    def boolean(self, key: str, default=_MISSING) -> bool:
        """Return a boolean."""
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false; got {_kind(value)}")
        return value

    def array(
        self,
        key: str,
        shape: tuple,
        default=_MISSING,
        *,
        allow_inf: bool = False,
        value=_MISSING,
    ) -> np.ndarray:
        """Return a float array of the given shape (``None`` entries are free).

        Parameters
        ----------
        key : str
            Dotted key (used for the value and in messages).
        shape : tuple of int or None
            Expected shape; ``None`` accepts any length on that axis.
        default : optional
            Returned when the key is absent.
        allow_inf : bool
            Accept ``inf``/``-inf`` entries.
        value : optional
            Use this value instead of looking ``key`` up.
        """
        if value is _MISSING:
            value = self.raw(key, default)
            if value is default and default is not _MISSING:
                return value
        arr = _nested_to_array(value, len(shape))
        if arr is None:
            want = "a number" if not shape else f"a {len(shape)}-D array of numbers"
            raise self.error(key, f"must be {want} with shape {_shape_text(shape)}")
        if arr.shape != tuple(s if s is not None else g for s, g in zip(shape, arr.shape, strict=False)):
            raise self.error(key, f"has shape {arr.shape}; expected {_shape_text(shape)}")
        bad = np.isnan(arr) if allow_inf else ~np.isfinite(arr)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise self.error(key, f"entry {list(idx)} is not finite ({float(arr[idx])!r})")
        return arr

    def names(self, key: str, known: Iterable[str], what: str) -> list[str]:
        """Return a list of names, each of which must be in ``known``."""
        value = self.raw(key)
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.error(key, f"must be a list of {what} names")
        known = tuple(known)
        for v in value:
            if v not in known:
                raise self.error(
                    key,
                    f"unknown {what} {v!r}; declared {what}s are: " + ", ".join(known),
                    SpecNameError,
                )
        return value


def _kind(value) -> str:
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "an array",
        dict: "a table",
    }.get(type(value), type(value).__name__)


def _shape_text(shape) -> str:
    return "(" + ", ".join("*" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def _nested_to_array(value, ndim: int):
    """Convert nested lists of numbers to a float array of exactly ``ndim`` dims."""

    def depth_ok(v, d):
        if d == 0:
            return isinstance(v, int | float) and not isinstance(v, bool)
        return isinstance(v, list) and all(depth_ok(x, d - 1) for x in v)

    if not depth_ok(value, ndim):
        return None
    try:
        arr = np.array(value, dtype=float)
    except ValueError:  # ragged
        return None
    if arr.ndim != ndim:
        return None
    return arr

"""The one validator behind every YAML file of the project (robot descriptions, scenarios):
each failure is one line naming the file, the key path and the expected value."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

TOP_LEVEL = "(top level)"


class Reader:
    """Validation helpers for one file; raise ``error`` (a ValueError subclass) on failure."""

    def __init__(self, source: str, error: type[ValueError]):
        self.source = source
        self.error = error

    def fail(self, path: str, expected: str, got: Any = None, *, show_got: bool = True):
        tail = f", got {got!r}" if show_got else ""
        raise self.error(f"{self.source}: {path}: expected {expected}{tail}")

    def keys(self, value: dict, path: str, allowed: set[str]) -> None:
        unknown = sorted(set(value) - allowed)
        if unknown:
            where = unknown[0] if path == TOP_LEVEL else f"{path}.{unknown[0]}"
            self.fail(where, f"one of the keys {sorted(allowed)} (unknown key)", show_got=False)

    def mapping(self, value: Any, path: str, required: set[str], optional: set[str]) -> dict:
        if not isinstance(value, dict):
            self.fail(path, "a mapping", value)
        missing = sorted(required - value.keys())
        if missing:
            self.fail(path, f"key '{missing[0]}' (required keys: {sorted(required)})",
                      show_got=False)
        self.keys(value, path, required | optional)
        return value

    def number(self, value: Any, path: str, *, minimum: float | None = None,
               positive: bool = False) -> float:
        # YAML 1.1 reads '4e-4' (no dot) as a string and '.nan' as a float: handle both.
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            self.fail(path, "a number", value)
        try:
            number = float(value)
        except ValueError:
            self.fail(path, "a number", value)
        if not math.isfinite(number):
            self.fail(path, "a finite number", value)
        if positive and number <= 0.0:
            self.fail(path, "a positive number", value)
        if minimum is not None and number < minimum:
            self.fail(path, f"a number >= {minimum:g}", value)
        return number

    def vector(self, value: Any, path: str, length: int, *, positive: bool = False) -> np.ndarray:
        if not isinstance(value, (list, tuple)) or len(value) != length:
            self.fail(path, f"a list of {length} numbers", value)
        return np.array([self.number(v, f"{path}[{k}]", positive=positive)
                         for k, v in enumerate(value)])

    def optional_positive(self, value: Any, path: str) -> float | None:
        return None if value is None else self.number(value, path, positive=True)

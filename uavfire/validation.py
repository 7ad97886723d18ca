"""Checks of configuration values, declared beside the fields they guard.

Every numeric field of the config dataclasses (``Scenario``, ``TaskConfig``,
``RewardConfig``, ``TrainConfig``) names its rule in a table that its ``__post_init__``
passes to :func:`check_fields`: a number must be finite and inside its range, an integer an
``int`` (not a bool, not ``2.7``), a flag a bool.  A value that breaks its rule is a one-line
``ValueError`` naming the field, the rule and the value.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Number:
    """A finite real number (an integer when ``integer``) in a range; ``None``: unbounded."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a finite number"
        bounds = self.bounds()
        return f"{kind} {bounds}" if bounds else kind

    def bounds(self) -> str:
        """The range alone, e.g. ``> 0 and <= 50`` ("" when unbounded)."""
        low = None if self.low is None else (">" if self.low_open else ">=") + f" {self._show(self.low)}"
        high = None if self.high is None else ("<" if self.high_open else "<=") + f" {self._show(self.high)}"
        return " and ".join(part for part in (low, high) if part)

    def _show(self, bound: float) -> str:
        return str(int(bound)) if self.integer else f"{bound:g}"

    def check(self, name: str, value: Any) -> None:
        if not self.accepts(value):
            raise ValueError(f"{name} must be {self.describe()}, got {shown(value)}{string_hint(value)}")

    def accepts(self, value: Any) -> bool:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return False
        if self.integer and not isinstance(value, numbers.Integral):
            return False
        try:
            if not math.isfinite(float(value)):
                return False
        except OverflowError:  # an int too large for a float
            return False
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return not (self.high is not None and (value >= self.high if self.high_open else value > self.high))


def shown(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, for messages."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def string_hint(value: Any) -> str:
    """For a string that reads as a number (YAML takes ``1e-3``, an exponent without a sign
    or a dot, as text): how to write it; else ""."""
    if isinstance(value, str) and _parses_as_number(value):
        return " (a string: YAML reads 1e-3 as text, write 1.0e-3)"
    return ""


def _parses_as_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def Integer(low: int | None = None, high: int | None = None) -> Number:  # noqa: N802 - reads as a type
    """An ``int`` in ``[low, high]``."""
    return Number(low, high, integer=True)


MAX_SEED = 2**32 - 1
"""The largest seed: ``numpy.random.seed`` (which SB3 calls) takes no more.  Every seed a
command takes (``train``, ``eval``, ``render``, ``select``, ``figures``, a sweep's) is held
to 0..MAX_SEED (:data:`SEED`, :func:`check_seed`)."""
SEED = Integer(0, MAX_SEED)


def check_seed(flag: str, value: Any) -> None:
    """``ValueError`` unless ``value`` is a seed (0..:data:`MAX_SEED`); ``flag`` names it."""
    if not SEED.accepts(value):
        raise ValueError(f"{flag} must be >= 0 and <= {MAX_SEED}, got {shown(value)}")


POSITIVE = Number(0.0, low_open=True)
NON_NEGATIVE = Number(0.0)
PROBABILITY = Number(0.0, 1.0)
ANY = Number()
LENGTH = Number(0.0, 1000.0)
"""A distance in metres: up to 1 km, fifty arena widths (a typo such as 1e300 is refused)."""


@dataclass(frozen=True)
class Flag:
    """A bool (YAML ``true``/``false``), not a string or a number."""

    def check(self, name: str, value: Any) -> None:
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be true or false, got {shown(value)}")


@dataclass(frozen=True)
class Choice:
    """One of fixed strings."""

    options: tuple[str, ...]

    def check(self, name: str, value: Any) -> None:
        if not isinstance(value, str) or value not in self.options:
            raise ValueError(f"{name} must be one of {list(self.options)}, got {shown(value)}")


@dataclass(frozen=True)
class ListOf:
    """A list (or tuple) of ``length`` items (any length ``min_length``..``max_length``
    when ``length`` is None), each checked by ``item``."""

    item: Number
    length: int | None = None
    min_length: int = 0
    max_length: int = 1000

    def check(self, name: str, value: Any) -> None:
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise ValueError(f"{name} must be a list, got {shown(value)}")
        if self.length is not None and len(value) != self.length:
            raise ValueError(f"{name} must hold {self.length} values, got {shown(list(value))}")
        if not self.min_length <= len(value) <= self.max_length:
            size = f"{self.min_length}..{self.max_length}"
            raise ValueError(f"{name} must hold {size} values, got {len(value)}")
        for index, item in enumerate(value):
            self.item.check(f"{name}[{index}]", item)


def check_fields(instance: Any, rules: dict[str, Any]) -> None:
    """Check each named field of ``instance`` against its rule (``ValueError`` on the first
    that breaks it)."""
    for name, rule in rules.items():
        rule.check(name, getattr(instance, name))

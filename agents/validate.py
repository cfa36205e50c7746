"""Field checks for the agents' frozen configuration dataclasses.

Each helper raises ``rip_env.errors.InvalidOptionError`` naming the field, what was expected and
what was found, so that a bad configuration fails when the agent is built, never mid-run.
Booleans are refused where a number is expected (``True`` is an ``int`` in Python).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

from rip_env.errors import InvalidOptionError


def _is_real(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def real(name: str, v: Any, *, lo: float = -math.inf, hi: float = math.inf,
         lo_open: bool = False, hi_open: bool = False, unit: str = "") -> None:
    """``v`` is a finite real number in [lo, hi] (or open at either end)."""
    lo_ok = _is_real(v) and math.isfinite(v) and (v > lo if lo_open else v >= lo)
    if not (lo_ok and (v < hi if hi_open else v <= hi)):
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        rng = f"a finite number in {left}{lo:g}, {hi:g}{right}"
        if lo == 0.0 and lo_open and hi == math.inf:
            rng = "a finite number > 0"
        elif lo == 0.0 and hi == math.inf:
            rng = "a finite number >= 0"
        raise InvalidOptionError(f"{name}: expected {rng}{' ' + unit if unit else ''}, found {v!r}")


def positive(name: str, v: Any, unit: str = "") -> None:
    """``v`` is a finite number > 0."""
    real(name, v, lo=0.0, lo_open=True, unit=unit)


def non_negative(name: str, v: Any, unit: str = "") -> None:
    """``v`` is a finite number >= 0."""
    real(name, v, lo=0.0, unit=unit)


def optional_positive(name: str, v: Any, unit: str = "") -> None:
    """``v`` is None or a finite number > 0."""
    if v is not None:
        if not (_is_real(v) and math.isfinite(v) and v > 0):
            raise InvalidOptionError(
                f"{name}: expected None or a finite number > 0{' ' + unit if unit else ''}, found {v!r}"
            )


def integer(name: str, v: Any, *, lo: int = 0) -> None:
    """``v`` is an integer >= lo."""
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < lo:
        raise InvalidOptionError(f"{name}: expected an integer >= {lo}, found {v!r}")


def boolean(name: str, v: Any) -> None:
    """``v`` is True or False."""
    if not isinstance(v, bool):
        raise InvalidOptionError(f"{name}: expected True or False, found {v!r}")


def choice(name: str, v: Any, options: tuple[str, ...]) -> None:
    """``v`` is one of ``options``."""
    if not isinstance(v, str) or v not in options:
        raise InvalidOptionError(f"{name}: expected one of {list(options)}, found {v!r}")


def instance(name: str, v: Any, cls: type) -> None:
    """``v`` is a ``cls``."""
    if not isinstance(v, cls):
        raise InvalidOptionError(f"{name}: expected a {cls.__name__}, found {v!r}")

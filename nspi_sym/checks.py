"""Argument checks shared by the core, the controllers and the campaigns.

Each check returns the value in its checked type (a float, an int, an array) or raises a
:class:`~nspi_sym.errors.ConfigError` of one form, ``"{owner}{name}={value!r} must be ...{hint}"``:
``owner`` prefixes the message with who asks (``"MPPI: "``, ``"panda_plant: "``), ``hint`` ends
it with what the value means (``" (M, the number of rollouts)"``). A bool is never a number.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np

from .errors import ConfigError, NspiDeprecationWarning

__all__ = [
    "choice",
    "finite_number",
    "in_range",
    "integer",
    "is_integer",
    "is_number",
    "non_negative",
    "optional_integer",
    "positive",
    "renamed",
    "vector",
]


def is_number(value) -> bool:
    """Whether ``value`` is a real number (int, float or a NumPy number; not a bool)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def is_integer(value) -> bool:
    """Whether ``value`` is an integer (int or a NumPy integer; not a bool)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _shown(value):
    """A NumPy number as the Python number it stands for (its repr names no type)."""
    if isinstance(value, np.floating):
        return float(value)
    return int(value) if isinstance(value, np.integer) else value


def finite_number(value, name: str, *, owner: str = "", hint: str = "") -> float:
    """``value`` as a float: any finite number."""
    if not is_number(value) or not math.isfinite(value):
        raise ConfigError(f"{owner}{name}={_shown(value)!r} must be a finite number{hint}")
    return float(value)


def positive(value, name: str, *, owner: str = "", hint: str = "") -> float:
    """``value`` as a float: a finite number > 0."""
    if not is_number(value) or not math.isfinite(value) or not value > 0:
        raise ConfigError(f"{owner}{name}={_shown(value)!r} must be a finite number > 0{hint}")
    return float(value)


def non_negative(value, name: str, *, owner: str = "", hint: str = "") -> float:
    """``value`` as a float: a finite number >= 0."""
    if not is_number(value) or not math.isfinite(value) or not value >= 0:
        raise ConfigError(f"{owner}{name}={_shown(value)!r} must be a finite number >= 0{hint}")
    return float(value)


def integer(
    value,
    name: str,
    minimum: int = 1,
    *,
    maximum: int | None = None,
    odd: bool = False,
    owner: str = "",
    hint: str = "",
) -> int:
    """``value`` as an int >= ``minimum`` (and <= ``maximum`` if given; odd if ``odd``)."""
    if (
        not is_integer(value)
        or value < minimum
        or (maximum is not None and value > maximum)
        or (odd and value % 2 == 0)
    ):
        below = "" if maximum is None else f" and <= {maximum}"
        raise ConfigError(
            f"{owner}{name}={_shown(value)!r} must be an {'odd ' if odd else ''}integer >= {minimum}{below}{hint}"
        )
    return int(value)


def in_range(
    value, name: str, lower, upper, *, integer: bool = False, upper_name: str = "", owner: str = "", hint: str = ""
):
    """``value`` in the half-open interval [lower, upper): a float, or an int with ``integer``.

    ``upper_name`` names a bound that is another argument (``"window"``): the message then
    reads "in [0, window) = [0, 9)".
    """
    ok = is_integer(value) if integer else is_number(value)
    if not (ok and lower <= value < upper):
        span = f"[{lower}, {upper})" if not upper_name else f"[{lower}, {upper_name}) = [{lower}, {upper})"
        kind = "an integer" if integer else "a number"
        raise ConfigError(f"{owner}{name}={_shown(value)!r} must be {kind} in {span}{hint}")
    return int(value) if integer else float(value)


def optional_integer(
    value, name: str, minimum: int = 1, *, none: str = "", owner: str = "", hint: str = ""
) -> int | None:
    """None (``none`` says what it means: "all cores") or ``value`` as an int >= ``minimum``."""
    if value is None:
        return None
    if not is_integer(value) or value < minimum:
        meaning = f" ({none})" if none else ""
        raise ConfigError(f"{owner}{name}={_shown(value)!r} must be None{meaning} or an integer >= {minimum}{hint}")
    return int(value)


def choice(value, name: str, choices: Sequence, *, owner: str = "", hint: str = ""):
    """``value`` itself, one of ``choices``."""
    if isinstance(value, (list, dict, set)) or value not in choices:
        raise ConfigError(f"{owner}{name}={value!r} must be one of {list(choices)}{hint}")
    return value


def vector(value, n: int, name: str, *, finite: bool = True, owner: str = "", hint: str = "") -> np.ndarray:
    """``value`` as a float array of shape (n,); with ``finite``, no NaN or inf."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}{name}={value!r} must be {n} numbers{hint}") from None
    if arr.shape != (n,):
        raise ConfigError(f"{owner}{name} has shape {arr.shape}; give {n} numbers{hint}")
    if finite and not np.all(np.isfinite(arr)):
        raise ConfigError(f"{owner}{name}={arr.tolist()} must be finite{hint}")
    return arr


def renamed(who: str, old: str, new: str, old_value, new_value):
    """The value of keyword ``new`` of ``who`` when the caller may still give it under its
    deprecated name ``old``: ``old_value`` (with a :class:`DeprecationWarning` naming the new
    spelling) if given, else ``new_value``. Both given is an error. None means not given."""
    if old_value is None:
        return new_value
    if new_value is not None:
        raise ConfigError(f"{who}: give {new}= only ({old}= is its deprecated name)")
    warnings.warn(f"{who}({old}=...) is deprecated; use {who}({new}=...)", NspiDeprecationWarning, stacklevel=3)
    return old_value

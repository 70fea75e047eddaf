"""Named symbolic parameters: obstacle centres, goals, gains that can change without re-deriving.

A :class:`Parameter` couples a CasADi SX symbol with a default numeric value. Compiled
functions take all parameters of a hierarchy as one flat vector ``p``; a
:class:`ParameterSet` knows the layout of that vector, so values can be given by name.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import ConfigError, ModelError


@dataclass(frozen=True, eq=False)
class Parameter:
    """A named SX parameter of shape ``(rows, 1)`` with a default value."""

    name: str
    symbol: ca.SX
    default: np.ndarray

    @property
    def size(self) -> int:
        return int(self.symbol.numel())


def parameter(name: str, default) -> Parameter:
    """Create a parameter called ``name`` whose shape is that of ``default`` (a number or vector)."""
    value = np.atleast_1d(np.asarray(default, dtype=float)).ravel()
    if not np.all(np.isfinite(value)):
        raise ModelError(f"parameter {name!r}: default {default!r} is not finite; give a finite number or vector")
    return Parameter(name, ca.SX.sym(name, value.size), value)


def _count(size: int) -> str:
    return "a number" if size == 1 else f"{size} numbers"


class ParameterSet:
    """An ordered collection of parameters, packed into one flat vector ``p`` for compiled functions."""

    def __init__(self, parameters: Iterable[Parameter] = ()):
        self._items: dict[str, Parameter] = {}
        for par in parameters:
            self.add(par)

    def add(self, par: Parameter) -> None:
        known = self._items.get(par.name)
        if known is not None:
            if known is par:
                return
            raise ModelError(
                f"two different parameters are both named {par.name!r}; give each task or controller a unique name"
            )
        self._items[par.name] = par

    def merge(self, other: ParameterSet) -> None:
        for par in other:
            self.add(par)

    def __iter__(self):
        return iter(self._items.values())

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, name: str) -> bool:
        return name in self._items

    def __getitem__(self, name: str) -> Parameter:
        return self._items[name]

    @property
    def names(self) -> list[str]:
        return list(self._items)

    @property
    def symbol(self) -> ca.SX:
        """All parameter symbols stacked in order (an empty 0x1 SX when there are none)."""
        if not self._items:
            return ca.SX(0, 1)
        return ca.vertcat(*(par.symbol for par in self._items.values()))

    @property
    def size(self) -> int:
        return sum(par.size for par in self._items.values())

    def symbols(self) -> list[ca.SX]:
        """The scalar SX symbols of every parameter, in vector order."""
        out: list[ca.SX] = []
        for par in self._items.values():
            out.extend(par.symbol[i] for i in range(par.size))
        return out

    def vector(self, values: Mapping[str, object] | None = None) -> np.ndarray:
        """The flat parameter vector: defaults, with ``values`` (name -> number or vector) overriding."""
        values = dict(values or {})
        unknown = sorted(set(values) - set(self._items))
        if unknown:
            raise ConfigError(f"unknown parameter(s) {unknown}; valid names: {self.names}")
        parts = []
        for name, par in self._items.items():
            raw = values.get(name, par.default)
            try:
                value = np.atleast_1d(np.asarray(raw, dtype=float)).ravel()
            except (TypeError, ValueError):
                raise ConfigError(
                    f"parameter {name!r} = {raw!r} must be {_count(par.size)} (default {par.default.tolist()})"
                ) from None
            if value.size != par.size:
                raise ConfigError(f"parameter {name!r} needs {par.size} value(s), got {value.size} ({values[name]!r})")
            if not np.all(np.isfinite(value)):
                raise ConfigError(f"parameter {name!r} must be finite, got {values[name]!r}")
            parts.append(value)
        return np.concatenate(parts) if parts else np.zeros(0)

    def unpack(self, vector: np.ndarray) -> dict[str, np.ndarray]:
        """Inverse of :meth:`vector`: name -> value."""
        out, start = {}, 0
        for name, par in self._items.items():
            out[name] = np.asarray(vector[start : start + par.size], dtype=float).copy()
            start += par.size
        return out

"""A task: a task map σ = h(x), its desired value, its activation and its parameters.

The task library in :mod:`nspi_sym.tasks` builds these; users may also write their own::

    task = Task("heading", h=system.select("heading"), target=[0.0])
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .errors import ModelError
from .params import Parameter, ParameterSet


def _column(value, what: str) -> ca.SX:
    if isinstance(value, Parameter):
        return value.symbol
    if isinstance(value, ca.MX):
        raise ModelError(f"{what} is an MX expression; use SX")
    try:
        out = ca.SX(np.asarray(value, dtype=float).reshape(-1, 1)) if not isinstance(value, ca.SX) else value
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{what} must be numbers, a Parameter or an SX expression, got {value!r}") from exc
    if out.size2() != 1:
        out = ca.reshape(out, out.numel(), 1)
    return out


@dataclass(eq=False)
class Task:
    """One task of a hierarchy.

    Attributes
    ----------
    name : identifier used to prefix parameter names and in reports.
    h : SX (m × 1), the task map σ = h(x).
    target : SX (m × 1), the desired value σ_d (numbers or parameter expressions).
    activation : SX (m × 1) with entries in [0, 1] (1 = active), or None for "always active".
        Row i inactive means σ_i contributes no input and no projection.
    params : the parameters that h, target and activation use.
    clearance : optional SX vector, signed distances to obstacle surfaces (m), used in metrics.
    smooth : True if ``activation`` is a smooth blend in [0, 1] rather than a 0/1 switch; the
        hierarchy then scales the task's input and projector by it (see :mod:`nspi_sym.hierarchy`).
    """

    name: str
    h: ca.SX
    target: ca.SX
    params: ParameterSet = field(default_factory=ParameterSet)
    activation: ca.SX | None = None
    clearance: ca.SX | None = None
    smooth: bool = False

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ModelError(f"task name {self.name!r} must be an identifier")
        self.h = _column(self.h, f"task {self.name!r}: h")
        self.target = _column(self.target, f"task {self.name!r}: target")
        if self.target.numel() == 1 and self.dim > 1:
            self.target = ca.repmat(self.target, self.dim, 1)
        if self.target.size1() != self.dim:
            raise ModelError(f"task {self.name!r}: target has {self.target.size1()} entries, h has {self.dim}")
        if self.activation is not None:
            self.activation = _column(self.activation, f"task {self.name!r}: activation")
            if self.activation.numel() == 1 and self.dim > 1:
                self.activation = ca.repmat(self.activation, self.dim, 1)
            if self.activation.size1() != self.dim:
                raise ModelError(
                    f"task {self.name!r}: activation has {self.activation.size1()} entries, h has {self.dim}"
                )
        if not isinstance(self.params, ParameterSet):
            self.params = ParameterSet(self.params)

    @property
    def dim(self) -> int:
        return int(self.h.size1())


def stack(tasks: Sequence[Task], name: str | None = None) -> Task:
    """Several tasks of equal rank stacked into one (rows concatenated)."""
    tasks = list(tasks)
    if not tasks:
        raise ModelError("stack() needs at least one task")
    if len(tasks) == 1:
        return tasks[0]
    params = ParameterSet()
    for t in tasks:
        params.merge(t.params)
    acts = [t.activation if t.activation is not None else ca.SX.ones(t.dim, 1) for t in tasks]
    any_act = any(t.activation is not None for t in tasks)
    clear = [t.clearance for t in tasks if t.clearance is not None]
    return Task(
        name=name or "_".join(t.name for t in tasks),
        h=ca.vertcat(*(t.h for t in tasks)),
        target=ca.vertcat(*(t.target for t in tasks)),
        params=params,
        activation=ca.vertcat(*acts) if any_act else None,
        clearance=ca.vertcat(*clear) if clear else None,
        smooth=any(t.smooth for t in tasks),
    )

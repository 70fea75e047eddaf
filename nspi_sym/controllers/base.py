"""The protocol of external level controllers (path integral, iLQR).

A PD level is part of the hierarchy's symbolic expression. An *external* controller's level
input u_k is a free input v_k of the hierarchy (see :mod:`nspi_sym.hierarchy`), chosen at run
time by a policy:

    policy = controller.bind(hierarchy, level_index)
    policy.reset(x0=..., mem=..., t0=0.0, T=..., dt=..., p=..., rng=..., method=..., input_limits=...)
    v_k = policy.command(step, t, x, mem[, v=v])   # every control step, n_u numbers
                                           # (v: the current inputs of all external levels,
                                           # passed when command() accepts it)
    policy.stats                           # dict name -> list, one entry per step

Inside its rollouts or its model, the policy sees the rest of the hierarchy as drift:
f̃ = f + Σ_{i≠k} G N_i u_i and G̃ = G N_k (the paper's eq. (double integrator 3)).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import ModelError


class ExternalController:
    """Base class: marks a controller as external and documents :meth:`bind`."""

    external = True

    def bind(self, hierarchy, level_index: int) -> Policy:  # pragma: no cover - interface
        raise NotImplementedError


class Policy:
    """Run-time state of an external controller on one hierarchy level."""

    stats: dict

    def reset(
        self,
        *,
        x0: np.ndarray,
        mem: np.ndarray,
        t0: float,
        T: float,
        dt: float,
        p: np.ndarray,
        rng: np.random.Generator,
        method: str = "euler",
        input_limits=None,
    ) -> None:  # pragma: no cover
        raise NotImplementedError

    def command(self, step: int, t: float, x: np.ndarray, mem: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


def scalar_cost(expr, what: str) -> ca.SX:
    """``expr`` as a scalar SX cost expression, or a :class:`ModelError` naming ``what``."""
    if isinstance(expr, ca.MX):
        raise ModelError(f"{what} is an MX expression; write costs with the system's SX symbols")
    try:
        out = ca.SX(expr)
    except Exception:
        raise ModelError(f"{what} must be a scalar SX expression of the state, got {type(expr).__name__}") from None
    if out.numel() != 1:
        raise ModelError(f"{what} has shape {out.shape}; a cost must be a scalar expression of x")
    return out

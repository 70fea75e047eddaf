"""The recipe of a path-integral level's rollout functions: bytes that determine them completely.

:meth:`~nspi_sym.controllers.pi_sampler.PathIntegralPolicy._step_functions` substitutes the
rollout state into the hierarchy's closed-loop input u(x, mem, v, p), its memory update and the
system's f and G, adds the costs, and eliminates common subexpressions (``ca.cse``): on
``panda-reach`` about 0.2 s of a 0.7 s cached build, before the lane kernel's cache can be asked.
:func:`rollout_recipe` serialises what those functions are made of instead (about 0.04 s there),
so a cached kernel is found by it (:func:`nspi_sym.codegen.lanes.recorded_fold_kernel`) and
the functions are built only when the kernel has to be.
"""

from __future__ import annotations

import sys

import casadi as ca

from ..codegen.derived import module_source


def rollout_recipe(policy) -> bytes:
    """Bytes that determine ``policy._step_functions()``: the serialised closed loop
    (u, memory update, f, G, the manifold's retraction x ⊕ d when the system has one), the
    running and terminal costs, the level's input slice and the sizes, and the source of the
    module that builds the functions from them (the policy's own)."""
    h, ctrl = policy.h, policy.ctrl
    x, mem, v, p = h.inputs
    d = ca.SX.sym("d", policy.nx)
    retract = getattr(h.system, "retract", None)
    step = ca.SX(0, 1) if retract is None else retract(x, d)
    parts = [h.u, h.mem_next, h.system.f, ca.vec(h.system.G), ctrl.running_cost, ctrl.terminal_cost, step]
    closed_loop = ca.Function("pi_recipe", [x, mem, v, p, d], parts)
    sl = policy.level.external_slice
    what = (ctrl.cost_timing, sl.start, sl.stop, h.n_v, policy.nx, policy.nu, policy.n_mem, retract is None)
    return closed_loop.serialize().encode() + repr(what).encode() + module_source(sys.modules[type(policy).__module__])

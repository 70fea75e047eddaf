"""The path-integral sampler: :class:`PathIntegralPolicy`, the run-time state of one
:class:`~nspi_sym.controllers.path_integral.PathIntegral` level (the estimator and its
options are documented there).

Sampler: NumPy owns noise, weights and the update. One rollout step (dynamics, every level's
controller, projectors, costs) is an SX function, folded over a block of B steps with
``mapaccum`` and mapped over a chunk of samples with ``map``, compiled to C and called with
zero copies through ``Function.buffer()``. Samples are split into fixed chunks; worker
threads take chunks w, w + T, ...; each chunk has its own random stream, so results are
identical for a given seed whatever the number of threads. Only a chunk's state and one
block of its noise are held at once (plus ε_0, or all noise when importance sampling needs it).
With ``PathIntegral(rollout=RolloutModel(...))`` all of it runs on the rollout model's hierarchy.
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ThreadPoolExecutor

import casadi as ca
import numpy as np

from ..codegen.compile import compile_function
from ..codegen.lanes import recorded_fold_kernel
from ..errors import ConfigError, ModelError
from .base import ExternalController, Policy
from .pi_recipe import rollout_recipe


class PathIntegralPolicy(Policy):
    """The sampler of one :class:`~nspi_sym.controllers.path_integral.PathIntegral` level (``ctrl``), bound to a hierarchy."""

    def __init__(self, ctrl: ExternalController, hierarchy, level_index: int):
        self._bind_level(ctrl, hierarchy, level_index)
        self._compile()
        self._projector, self._pool = ca.Function("pi_G2", self.h.inputs, [self.G2]), None

    @classmethod
    def symbolic(cls, ctrl: ExternalController, hierarchy, level_index: int) -> PathIntegralPolicy:
        """The checked level with its SX functions (:meth:`rollout_functions`, ``G2``), nothing compiled."""
        if getattr(ctrl, "rollout", None) is not None:
            raise ConfigError(
                "a PathIntegral with a rollout model cannot be exported: the exported step rolls out the level's "
                "own hierarchy and has no state or input map; export it without rollout="
            )
        obj = cls.__new__(cls)
        obj._bind_level(ctrl, hierarchy, level_index)
        return obj

    def _bind_level(self, ctrl: ExternalController, hierarchy, level_index: int) -> None:
        self.ctrl = ctrl
        own = hierarchy.levels[level_index]
        if own.external_slice is None or own.controller is not ctrl:
            raise ConfigError(f"level {level_index + 1} of the hierarchy is not controlled by this PathIntegral")
        self.rollout = getattr(ctrl, "rollout", None)
        self.outer = hierarchy  # the level's own hierarchy, whose input the policy returns
        if self.rollout is None:
            self.h, self.level = hierarchy, own
        else:  # the rollouts run on the rollout model's hierarchy; its maps connect the two
            self.rollout.check_outer(hierarchy, level_index)
            self.h = self.rollout.hierarchy
            self.level = self.h.levels[self.rollout.index]
        self.same_model = self.h is hierarchy
        hierarchy = self.h
        system = hierarchy.system
        allowed = {system.x[i].element_hash() for i in range(system.nx)}
        allowed |= {s.element_hash() for s in hierarchy.params.symbols()}
        for expr, what in ((ctrl.running_cost, "running_cost"), (ctrl.terminal_cost, "terminal_cost")):
            if ca.depends_on(expr, system.u):
                raise ModelError(f"{what} depends on the input u; PI costs are functions of the state")
            free = [str(s) for s in ca.symvar(expr) if s.element_hash() not in allowed]
            if free:
                raise ModelError(
                    f"{what} uses symbol(s) {free} that are neither states nor parameters of the hierarchy; "
                    f"pass extra cost parameters with PathIntegral(params=[...])"
                )
        self.nx, self.nu = system.nx, system.nu
        self.n_mem = hierarchy.n_mem
        self.nz = self.nx + self.n_mem + 1
        self.stats = {
            "ess": [],
            "lam": [],
            "entropy": [],
            "dropped": [],
            "min_cost": [],
            "rollout_ms": [],
            "horizon": [],
        }
        v_k = hierarchy.v[self.level.external_slice]
        if getattr(hierarchy, "composition", "projected") == "projected":
            G_tilde = ca.mtimes([system.G, self.level.N, ca.jacobian(self.level.u, v_k)])  # G N_k ∂u_k/∂v_k
        else:  # compensated: the levels below react to v_k too, G̃ = G ∂u/∂v_k
            G_tilde = ca.mtimes(system.G, ca.jacobian(hierarchy.u, v_k))
        self.G2 = G_tilde[system.actuated_rows(), :]

    def _compile(self) -> None:
        """The lane kernel, found by its recipe (:mod:`.pi_recipe`) before its functions are built."""
        ctrl = self.ctrl
        self._lanes, functions = None, None
        self.philox = ctrl.rng in ("philox", "philox4x32")  # counter-based noise drawn in the kernel
        if ctrl.backend in ("auto", "lanes"):
            self._lanes, functions = recorded_fold_kernel(
                rollout_recipe(self),
                self._step_functions,
                ctrl.lanes,
                box_muller=not self.philox,
                philox=ctrl.rng == "philox",
                precision=ctrl.precision,
                philox4x32=ctrl.rng == "philox4x32",
            )
            if self._lanes is None and (ctrl.backend == "lanes" or self.philox or ctrl.precision != "float64"):
                needs = f"rng={ctrl.rng}" if self.philox else ("backend=lanes" if ctrl.backend == "lanes" else "")
                needs = needs or f"precision={ctrl.precision!r}"
                raise ConfigError(f"{needs} needs a C compiler and libmvec (the lanes backend)")
        self.backend = "lanes" if self._lanes is not None else "casadi"
        self.L = ctrl.lanes if self._lanes is not None else 1
        # Lane kernel: NumPy draws float32 uniforms, the kernel turns them into normals (Box–Muller,
        # vectorised) and writes them back; ~4x cheaper than NumPy's normals. CasADi backend:
        # NumPy's float64 standard normals.
        # Philox (4x64 or 4x32): the kernel draws float64 normals itself (:mod:`nspi_sym.codegen.philox`).
        box = self._lanes is not None and not self.philox
        self.noise_dtype = np.float32 if box else np.float64
        self.n_draw = 2 * (-(-self.nu // 2)) if box else self.nu
        self.chunk = -(-ctrl.chunk // self.L) * self.L
        if self._lanes is None:
            self._kernel = self._casadi_block(*(functions or self._step_functions()))

    # ---------------------------------------------------------------- symbolic
    def rollout_functions(self) -> tuple[ca.Function, ca.Function]:
        """The rollout step and terminal functions (:meth:`_step_functions`), for code generation."""
        return self._step_functions()

    def _step_functions(self) -> tuple[ca.Function, ca.Function]:
        """SX functions of one rollout step and of the terminal cost.

        step(z, ε, ū, mask, mem, v, p, consts, term) -> z⁺ with z = [x; mem; S]: one Euler step of
        the closed loop with this level's input ū + ŝ ε/√Δt (the other external levels held at
        v) and the hierarchy's u clipped to [u_min, u_max] as :func:`nspi_sym.simulate` clips it,
        S += mask·(L(x)Δt + importance-sampling correction), with x the state at the start of the
        step (``cost_timing="start"``, as the iLQR cost Σ_{t<H} L(x_t)Δt + φ(x_H)) or at its end
        (``"end"``, the paper's Σ_{i=1}^{τ} L(x_i)Δt). final(z, mem, v, p, consts,
        term) -> z with S += term·φ(x). consts = [Δt, ŝ, α, importance sampling on, u_min, u_max].
        """
        h, ctrl = self.h, self.ctrl
        x, mem, v, p = h.inputs
        nx, nu, nm = self.nx, self.nu, self.n_mem
        z = ca.SX.sym("z", self.nz)
        eps = ca.SX.sym("eps", nu)
        ubar = ca.SX.sym("ubar", nu)
        mask = ca.SX.sym("mask")
        consts = ca.SX.sym("consts", 4 + 2 * nu)
        term = ca.SX.sym("terminal")
        dt, s_hat, alpha, is_on = consts[0], consts[1], consts[2], consts[3]
        u_min, u_max = consts[4 : 4 + nu], consts[4 + nu : 4 + 2 * nu]
        sl = self.level.external_slice
        v_k = ubar + s_hat * eps / ca.sqrt(dt)
        parts = []
        if sl.start > 0:
            parts.append(v[: sl.start])
        parts.append(v_k)
        if sl.stop < h.n_v:
            parts.append(v[sl.stop :])
        v_full = ca.vertcat(*parts)
        xs, ms, S = z[:nx], z[nx : nx + nm], z[nx + nm]
        u = ca.fmin(ca.fmax(ca.substitute(h.u, ca.vertcat(x, mem, v), ca.vertcat(xs, ms, v_full)), u_min), u_max)
        mem_next = ca.substitute(h.mem_next, ca.vertcat(x, mem), ca.vertcat(xs, ms))
        xdot = ca.substitute(h.system.f + ca.mtimes(h.system.G, u), x, xs)
        retract = getattr(h.system, "retract", None)  # a floating base: x ⊕ Δt ẋ on its manifold
        x_next = xs + mask * dt * xdot if retract is None else retract(xs, mask * dt * xdot)
        L_charged = ca.substitute(ctrl.running_cost, x, xs if ctrl.cost_timing == "start" else x_next)
        correction = is_on * (alpha * s_hat * ca.dot(ubar, eps) * ca.sqrt(dt) + 0.5 * alpha * ca.dot(ubar, ubar) * dt)
        S_next = S + mask * (L_charged * dt + correction)
        m_next = ca.if_else(mask > 0, mem_next, ms) if nm else ca.SX(0, 1)
        z_next = ca.cse(ca.vertcat(x_next, m_next, S_next))
        step = ca.Function("pi_step", [z, eps, ubar, mask, mem, v, p, consts, term], [z_next])
        phi = ca.substitute(ctrl.terminal_cost, x, xs)
        final = ca.Function("pi_final", [z, mem, v, p, consts, term], [ca.vertcat(z[: self.nz - 1], S + term * phi)])
        return step, final

    def _casadi_block(self, step: ca.Function, final: ca.Function) -> ca.Function:
        """CasADi backend: step folded over B steps (mapaccum), then final, mapped over a chunk."""
        h, ctrl = self.h, self.ctrl
        B, nu = ctrl.block, self.nu
        acc = step.mapaccum("pi_acc", B)
        Z0 = ca.MX.sym("z0", self.nz)
        E = ca.MX.sym("E", nu, B)
        Ub = ca.MX.sym("Ubar", nu, B)
        Mk = ca.MX.sym("mask", 1, B)
        consts = [
            ca.MX.sym("mem", self.n_mem),
            ca.MX.sym("v", h.n_v),
            ca.MX.sym("p", h.params.size),
            ca.MX.sym("consts", 4 + 2 * nu),
            ca.MX.sym("terminal"),
        ]
        traj = acc(Z0, E, Ub, Mk, *(ca.repmat(c, 1, B) for c in consts))
        z_out = final(traj[:, B - 1], *consts)
        blk = ca.Function("pi_block", [Z0, E, Ub, Mk, *consts], [z_out])
        if step.n_instructions() * B <= 40_000:
            # expand() unrolls the fold into straight-line SX (faster than the looped mapaccum
            # here); large hierarchies keep the loop so that the C code stays small
            blk = blk.expand()
            blk = ca.Function("pi_block_sx", blk.sx_in(), [ca.cse(o) for o in blk.call(blk.sx_in())])
        return compile_function(blk.map(f"pi_block_map{self.chunk}", "serial", self.chunk, [2, 3, 4, 5, 6, 7, 8], []))

    # ---------------------------------------------------------------- run time
    def reset(self, *, x0, mem, t0, T, dt, p, rng, method="euler", input_limits=None) -> None:
        if method != "euler":
            raise ConfigError(
                f"PathIntegral rollouts use explicit Euler like the paper; simulate with method='euler', not {method!r}"
            )
        ctrl = self.ctrl
        self.dt = float(dt)  # the rollouts' Euler step: Δt, or a rollout model's own Δt_r
        self.n_total = int(round((T - t0) / dt))
        if self.rollout is not None:
            p, input_limits = self.rollout.run_values(p, input_limits, self.same_model)
            self.dt = self.rollout.rollout_step(self.dt, ctrl.horizon)
        self.ratio = float(dt) / self.dt  # the nominal advances by Δt/Δt_r rollout steps per control step
        self.p = np.array(p, dtype=float, order="C")  # a copy: a params map rewrites it in place
        if self.p.size != self.h.params.size:
            raise ConfigError(f"p has {self.p.size} entries; the hierarchy has {self.h.params.size} parameters")
        M, c, L = ctrl.samples, self.chunk, self.L
        G = c // L
        self.n_chunks = -(-M // c)
        self.M_pad = self.n_chunks * c
        draw = int(rng.integers(2**63))
        seeds = np.random.SeedSequence(draw).spawn(self.n_chunks)
        self.philox_seed = (draw if ctrl.seed is None else ctrl.seed) if self.philox else None
        self.rngs = [np.random.Generator(np.random.PCG64(s)) for s in seeds]
        self.threads = max(1, min(ctrl.threads or os.cpu_count() or 1, self.n_chunks))
        B = ctrl.block
        H_max = self.n_total if ctrl.horizon is None else ctrl.horizon
        self.n_blocks_max = -(-H_max // B)
        self.nominal = np.zeros((self.n_blocks_max * B, self.nu))
        # lane-major storage: sample j = (group g, lane l) with j = g·L + l
        self.eps0 = np.zeros((self.M_pad // L, self.nu, L), dtype=self.noise_dtype)
        self.S = np.zeros(self.M_pad)
        keep = ctrl.importance_sampling or ctrl.keep_noise
        self.noise_all = (
            np.zeros((self.M_pad // L, self.n_blocks_max * B, self.nu, L), dtype=self.noise_dtype) if keep else None
        )
        self._scratch = []
        for _ in range(self.threads):
            bufs = {
                "noise": np.zeros((G, B, self.n_draw, L), dtype=self.noise_dtype),
                "z_a": np.zeros((G, self.nz, L)),
                "z_b": np.zeros((G, self.nz, L)),
            }
            if self.philox:  # (k0, k1, n, j0, t0): key (seed, level index), control step, first sample, first step
                bufs["ctl"] = np.array([self.philox_seed, self.level.index, 0, 0, 0], dtype=np.uint64)
            if self._lanes is None:
                bufs["casadi"] = self._kernel.buffer()
            self._scratch.append(bufs)
        lo, hi = rollout_limits(input_limits, self.nu)
        self.consts = np.concatenate(
            [[self.dt, ctrl.noise, ctrl.alpha, 1.0 if ctrl.importance_sampling else 0.0], lo, hi]
        )
        self._terminal_on, self._terminal_off = np.ones(1), np.zeros(1)  # kept alive: kernels hold raw pointers
        if self._pool is not None:
            self._pool.shutdown()
        self._pool = ThreadPoolExecutor(max_workers=self.threads) if self.threads > 1 else None
        for key in self.stats:
            self.stats[key] = []
        self._smooth = ctrl.smoothing.start() if ctrl.smoothing is not None else None
        self._sized_for = self._sizes()

    SIZES = ("samples", "block", "horizon", "threads", "importance_sampling", "keep_noise")

    def _sizes(self) -> dict:
        """The controller's options the buffers of :meth:`reset` were sized for."""
        return {name: getattr(self.ctrl, name) for name in self.SIZES}

    def _check_sizes(self) -> None:
        sized = getattr(self, "_sized_for", None) or {}
        changed = {k: (old, getattr(self.ctrl, k)) for k, old in sized.items() if getattr(self.ctrl, k) != old}
        if changed:
            said = ", ".join(f"{k} from {old!r} to {new!r}" for k, (old, new) in changed.items())
            raise ConfigError(
                f"the PathIntegral's {said} after its sampler was reset: its buffers are sized for the old values; "
                f"reset it again (Controller.reset, or simulate) before the next step"
            )

    def close(self) -> None:
        """Stop the sampler's worker threads (a later reset() starts them again)."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    @property
    def noise(self) -> np.ndarray | None:
        """The last step's noise as (M, H, n_u) (needs keep_noise or importance sampling)."""
        if self.noise_all is None:
            return None
        n = self.noise_all
        return n.transpose(0, 3, 1, 2).reshape(-1, n.shape[1], self.nu)[: self.ctrl.samples]

    def command(self, step: int, t: float, x, mem, v=None) -> np.ndarray:
        self._check_sizes()
        ctrl = self.ctrl
        H = (self.n_total - step) if ctrl.horizon is None else ctrl.horizon
        if H < 1:
            raise ConfigError(f"step {step} is past the final time; the shrinking horizon has no steps left")
        B = ctrl.block
        n_blocks = -(-H // B)
        x = np.asarray(x, dtype=float)
        x_own = x
        mem = np.ascontiguousarray(mem, dtype=float)
        v_now = np.zeros(self.h.n_v) if v is None else np.array(v, dtype=float)
        if self.rollout is not None:  # the rollouts start at x_r = s(x), with p_r = π(x) given a params map
            x = self.rollout.start(x, self.p)
            if not self.same_model:
                mem = np.ascontiguousarray(self.h.initial_memory(x, self.p), dtype=float).ravel()
                v_now = np.zeros(self.h.n_v)
        z0 = np.concatenate([x, mem, [0.0]])
        masks = (np.arange(n_blocks * B) < H).astype(float).reshape(n_blocks, B)
        nominal = self.nominal[: n_blocks * B]
        # (B, n_u) C order is CasADi's column-major (n_u × B)
        nominal_blocks = [nominal[b * B : (b + 1) * B].copy() for b in range(n_blocks)]
        mask_blocks = [np.ascontiguousarray(masks[b]) for b in range(n_blocks)]
        t0 = time.perf_counter()
        args = (z0, n_blocks, nominal_blocks, mask_blocks, mem, v_now, step)
        if self._pool is None:
            self._work(0, *args)
        else:
            list(self._pool.map(lambda w: self._work(w, *args), range(self.threads)))
        rollout_ms = (time.perf_counter() - t0) * 1e3
        M = ctrl.samples
        S = self.S[:M]
        finite = np.isfinite(S)
        dropped = int(M - finite.sum())
        if dropped == M:
            raise FloatingPointError(
                f"all {M} rollout costs are non-finite at t = {t:g} s; the dynamics or the cost diverge "
                f"within the horizon (reduce the noise, the horizon or dt)"
            )
        lam = ctrl.lam
        if ctrl.ess_target is not None:  # adaptive temperature: ESS(λ_t) = ess_target·M
            lam = temperature_for_ess(S, ctrl.ess_target * M, lam_default=ctrl.lam)
        w = normalised_weights(S, lam)
        ess = 1.0 / float(np.sum(w**2))
        nz = w[w > 0]
        entropy = float(-np.sum(nz * np.log(nz)))
        scale = ctrl.noise / math.sqrt(self.dt)
        w_lane = np.zeros(self.M_pad)
        w_lane[:M] = w
        w_lane = w_lane.reshape(-1, self.L)  # (groups, lanes)
        if ctrl.importance_sampling:
            noise = self.noise_all[:, : n_blocks * B]
            delta = scale * np.einsum("gtil,gl->ti", noise, w_lane)
            self.nominal[: n_blocks * B] += delta * masks.reshape(-1, 1)
            if self._smooth is not None:
                self.nominal[:H] = self._smooth.smooth(self.nominal[:H])
            u_tilde, r, n = self.nominal[0].copy(), self.ratio, self.nominal
            n[:-1] = n[1:].copy() if r == 1 else (1 - r) * n[:-1] + r * n[1:]  # ū(t + Δt), linear between steps
            n[-1] = 0.0 if r == 1 else (1 - r) * n[-1]
        else:
            u_tilde = scale * np.einsum("gil,gl->i", self.eps0, w_lane)
            if self._smooth is not None:
                u_tilde = self._smooth.smooth(u_tilde)[0]
        G2 = self._projector(x, mem, v_now, self.p).full()
        u_tilde = np.linalg.pinv(G2, rcond=1e-10) @ (G2 @ u_tilde)
        if self._smooth is not None:
            self._smooth.applied(u_tilde)
        now = (ess, lam, entropy, dropped, float(np.min(S[finite])), rollout_ms, H)
        for key, value in zip(("ess", "lam", "entropy", "dropped", "min_cost", "rollout_ms", "horizon"), now):
            self.stats[key].append(value)
        if self.rollout is not None and self.rollout.input_map is not None:  # v_k = m(x, ũ_r)
            return np.asarray(self.rollout.input_map(x_own, u_tilde), dtype=float).ravel()
        return u_tilde

    def _work(self, worker: int, z0, n_blocks, nominal_blocks, mask_blocks, mem, v_now, step: int = 0) -> None:
        """Roll out chunks worker, worker + threads, ... over the whole horizon."""
        ctrl = self.ctrl
        c, B, L = self.chunk, ctrl.block, self.L
        G = c // L
        bufs = self._scratch[worker]
        noise, z_a, z_b = bufs["noise"], bufs["z_a"], bufs["z_b"]
        flat_noise = noise.reshape(-1)
        tables = None
        if self._lanes is not None:
            # One validated pointer table per call; per block only the entries that change are
            # rewritten (as integers): building a table costs ~20 µs of GIL-held Python per
            # kernel call, during which no other thread can start its next call.
            first = (z_a, noise, nominal_blocks[0], mask_blocks[0], mem, v_now, self.p, self.consts, self._terminal_off)
            tables = self._lanes.pointers(first), self._lanes.pointers((z_b,))
            za_addr, zb_addr = z_a.ctypes.data, z_b.ctypes.data
            nominal_addr = [a.ctypes.data for a in nominal_blocks]
            mask_addr = [a.ctypes.data for a in mask_blocks]
            term_addr = self._terminal_off.ctypes.data, self._terminal_on.ctypes.data
            ctl = bufs.get("ctl")
            kernel = self._lanes.bound(ctl)
        for k in range(worker, self.n_chunks, self.threads):
            rng = self.rngs[k]
            groups = slice(k * G, (k + 1) * G)
            z_a[:] = z0[None, :, None]
            for b in range(n_blocks):
                if tables is not None:
                    arg_table, res_table = tables
                    arg_table[0], res_table[0] = za_addr, zb_addr
                    arg_table[2], arg_table[3] = nominal_addr[b], mask_addr[b]
                    arg_table[8] = term_addr[b == n_blocks - 1]
                    if self.philox:
                        ctl[2], ctl[3], ctl[4] = step, k * c, b * B
                    else:
                        rng.random(out=flat_noise, dtype=np.float32)  # uniforms; normals after the call
                    kernel(arg_table, res_table, G, B)
                    za_addr, zb_addr = zb_addr, za_addr
                else:
                    term = self._terminal_on if b == n_blocks - 1 else self._terminal_off
                    inputs = (z_a, noise, nominal_blocks[b], mask_blocks[b], mem, v_now, self.p, self.consts, term)
                    rng.standard_normal(out=flat_noise)
                    buf, trigger = bufs["casadi"]
                    for i, arr in enumerate(inputs):
                        buf.set_arg(i, memoryview(arr.reshape(-1)))
                    buf.set_res(0, memoryview(z_b.reshape(-1)))
                    trigger()
                # padding samples (j >= M) have zero weight, so their noise is never used
                if self.noise_all is not None:
                    self.noise_all[groups, b * B : (b + 1) * B] = noise[:, :, : self.nu]
                if b == 0:
                    self.eps0[groups] = noise[:, 0, : self.nu]
                z_a, z_b = z_b, z_a
            self.S[k * c : (k + 1) * c] = z_a[:, -1, :].reshape(-1)
        bufs["z_a"], bufs["z_b"] = z_a, z_b


def rollout_limits(input_limits, nu: int) -> tuple[np.ndarray, np.ndarray]:
    """(u_min, u_max) as n_u vectors from the ``input_limits`` that simulate passes (None: ±inf)."""
    if input_limits is None:
        return np.full(nu, -np.inf), np.full(nu, np.inf)
    lo, hi = (np.broadcast_to(np.asarray(b, dtype=float), (nu,)).copy() for b in input_limits)
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
        raise ConfigError(f"input_limits ({lo.tolist()}, {hi.tolist()}) must be u_min <= u_max without NaN")
    return lo, hi


def normalised_weights(S: np.ndarray, lam: float) -> np.ndarray:
    """w_j = exp(−(S_j − min S)/λ) / Σ_i exp(−(S_i − min S)/λ); non-finite costs get weight 0.

    Shifting by the minimum keeps the largest weight at exactly 1 before normalising, so
    the sum is ≥ 1 and nothing underflows to 0/0 however large the costs are.
    """
    S = np.asarray(S, dtype=float)
    finite = np.isfinite(S)
    if not finite.any():
        raise FloatingPointError("every rollout cost is non-finite; no weights can be formed")
    shifted = np.where(finite, S - np.min(S[finite]), np.inf)
    w = np.exp(-shifted / lam)
    return w / np.sum(w)


ESS_RTOL = 1e-3  # temperature_for_ess: the returned λ is within a factor √(1 + rtol) of the exact root
ESS_LOW_GAP = 700.0  # λ_lo = (smallest positive cost gap)/700: the other weights are ≤ e⁻⁷⁰⁰ ≈ 1e-304
ESS_HIGH_GAP = 1e9  # λ_hi = (largest cost gap)·1e9: every weight is ≥ exp(−1e-9), ESS = n to float64
_LOG_LAM_MIN = math.log(np.finfo(float).tiny)  # the bracket stays within the positive normal floats
_LOG_LAM_MAX = math.log(np.finfo(float).max)


def effective_sample_size(S: np.ndarray, lam: float) -> float:
    """ESS(λ) = (Σ_j w_j)² / Σ_j w_j² of w_j = exp(−(S_j − min S)/λ); non-finite costs count as w_j = 0."""
    w = normalised_weights(S, lam)
    return 1.0 / float(np.sum(w**2))


def temperature_for_ess(S: np.ndarray, target: float, *, lam_default: float, rtol: float = ESS_RTOL) -> float:
    """The temperature λ at which the softmax weights of the costs ``S`` have ESS(λ) = ``target``.

    With d_j = S_j − min S ≥ 0 over the n finite costs (non-finite ones get weight 0, as in
    :func:`normalised_weights`), ESS(λ) = (Σ e^{−d_j/λ})² / Σ e^{−2d_j/λ} is the exponential of
    the order-2 Rényi entropy of the Gibbs distribution at temperature λ, which does not decrease
    with λ: it rises from n₀ = #{d_j = 0} (λ → 0⁺, the best rollouts alone) to n (λ → ∞, uniform).
    The root is bracketed by λ_lo = g_min/700 and λ_hi = g_max·10⁹ (g_min, g_max the smallest and
    largest positive gap d_j), where ESS equals n₀ and n to float64 precision, and found by
    bisection on log λ until λ_hi/λ_lo ≤ 1 + ``rtol`` (the bracket is clipped to the positive
    normal floats); the geometric midpoint is returned, so
    λ is within a factor √(1 + rtol) of the exact root (about 15–25 evaluations of ESS).

    Limits: ``target`` (a sample count, e.g. a fraction of M times M) is met as closely as the
    costs allow: at or below n₀ the result is λ_lo, at or above n it is λ_hi (nearly uniform
    weights). When the weights do not depend on λ at all (every finite cost equal, in
    particular a single finite cost) the result is ``lam_default``. If no cost is finite this
    raises :class:`FloatingPointError`, as :func:`normalised_weights` does. Units: λ has the
    units of the costs.
    """
    S = np.asarray(S, dtype=float)
    finite = np.isfinite(S)
    if not finite.any():
        raise FloatingPointError("every rollout cost is non-finite; no temperature can be formed")
    if not (math.isfinite(target) and target > 0):
        raise ConfigError(f"target={target!r} must be a finite number of samples > 0 (the desired ESS)")
    if not (math.isfinite(rtol) and rtol > 0):
        raise ConfigError(f"rtol={rtol!r} must be a finite number > 0 (relative tolerance on λ)")
    d = S[finite] - np.min(S[finite])
    gaps = d[d > 0]
    if gaps.size == 0:
        return float(lam_default)
    n0, n = d.size - gaps.size, d.size
    log_lo = max(math.log(float(np.min(gaps))) - math.log(ESS_LOW_GAP), _LOG_LAM_MIN)
    log_hi = min(math.log(float(np.max(gaps))) + math.log(ESS_HIGH_GAP), _LOG_LAM_MAX)

    def ess_at(log_lam: float) -> float:
        with np.errstate(over="ignore", under="ignore"):
            w = np.exp(-gaps * np.exp(-log_lam))  # gaps > 0, so an infinite 1/λ gives w = 0, never NaN
        return (n0 + float(np.sum(w))) ** 2 / (n0 + float(np.sum(w * w)))

    if target <= n0 or target <= ess_at(log_lo):
        return math.exp(log_lo)
    if target >= n or target >= ess_at(log_hi):
        return math.exp(log_hi)
    step = math.log1p(rtol)
    while log_hi - log_lo > step:
        mid = 0.5 * (log_lo + log_hi)
        if ess_at(mid) < target:
            log_lo = mid
        else:
            log_hi = mid
    return math.exp(0.5 * (log_lo + log_hi))

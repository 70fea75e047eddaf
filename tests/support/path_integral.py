"""The path-integral tests' fixtures: the paper's single-agent hierarchy with a PI goal level, a
bound policy, and the estimator written out sample by sample in NumPy."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.controllers.path_integral import SAMPLER_OPTIONS, PathIntegral, Sampler


def path_integral(**kwargs) -> PathIntegral:
    """``PathIntegral(**kwargs)`` with the sampler's options among ``kwargs`` given as its Sampler."""
    sampler = {k: kwargs.pop(k) for k in list(kwargs) if k in SAMPLER_OPTIONS}
    return PathIntegral(**kwargs, sampler=Sampler(**sampler))


def single_agent(pi: PathIntegral | None = None, **pi_kwargs):
    """The single-agent hierarchy, its PI goal level and its running cost; ``pi_kwargs`` are the
    PI level's options, the estimator's and the sampler's (threads=, block=, ...) alike."""
    system = ns.models.unicycle()
    obstacle = tasks.obstacle_distance(system)
    goal = tasks.position(system, target=(40.0, 0.0))
    p = system.select("position")
    cost = 0.07 * ca.sumsqr(p - goal.params["goal.goal"].symbol)
    if pi is None:
        opts = dict(
            samples=50, noise_variance=0.1, alpha=10.0, running_cost=cost, terminal_cost=cost, chunk=16, block=3
        )
        opts.update(pi_kwargs)
        pi = path_integral(**opts)
    h = ns.Hierarchy(system, [(obstacle, ns.PD(3.0, 0.0)), (goal, pi)])
    return h, pi, cost


def bound_policy(h, x0, T=1.0, dt=0.01, seed=0, **kwargs):
    level = h.external_levels[0]
    policy = level.controller.bind(h, level.index)
    p = h.parameter_vector()
    mem = h.initial_memory(x0, p)
    policy.reset(x0=np.asarray(x0, float), mem=mem, t0=0.0, T=T, dt=dt, p=p, rng=np.random.default_rng(seed), **kwargs)
    return policy, p, mem


# a state where the obstacle task is active (within 10 m, heading toward the centre)
ACTIVE = np.array([11.0, 1.0, 1.5, 0.1])


def brute_force_control(
    h, x0, noise, dt, s_hat, lam, running, terminal, p, level=1, task_space=False, limits=(-np.inf, np.inf)
):
    """The paper's estimator, written out sample by sample and step by step in NumPy.

    Each step charges L at its start state (as iLQR does) and applies u clipped to ``limits``
    (as :func:`nspi_sym.simulate` does). ``task_space``: G̃ = G N_k Λ_k⁺Λ_k, with Λ_k⁺Λ_k
    from NumPy's pseudo-inverse of the activation-scaled Λ_k at x0."""
    control = h.control_function()
    system = h.system
    xdot = ca.Function("xdot", [system.x, system.u], [system.f + ca.mtimes(system.G, system.u)])
    L = ca.Function("L", [system.x, h.p], [running])
    phi = ca.Function("phi", [system.x, h.p], [terminal])
    M, H, nu = noise.shape
    S = np.zeros(M)
    for j in range(M):
        x = np.array(x0, dtype=float)
        for t in range(H):
            v = s_hat * noise[j, t] / math.sqrt(dt)
            u, _ = control(x, np.zeros(0), v, p)
            u = np.clip(u.full().ravel(), *limits)
            S[j] += float(L(x, p)) * dt
            x = x + dt * xdot(x, u).full().ravel()
        S[j] += float(phi(x, p))
    w = np.exp(-(S - S.min()) / lam)
    u_tilde = s_hat / math.sqrt(dt) * (w @ noise[:, 0, :]) / w.sum()
    return level_input(h, x0, p, level, task_space, u_tilde), S


def level_input(h, x0, p, level: int, task_space: bool, u_tilde: np.ndarray) -> np.ndarray:
    """The input a PI level applies for its estimate ũ at x0: G̃₂⁺ G̃₂ ũ, with G̃ = G N_k (paper)
    or G N_k Λ_k⁺Λ_k (``task_space``, Λ_k⁺Λ_k from NumPy's pseudo-inverse) and G̃₂ its actuated rows."""
    system = h.system
    entry = h.levels[level]
    G_N, Lam = (
        f.full()
        for f in ca.Function("G2", h.inputs, [ca.mtimes(system.G, entry.N), entry.Lambda])(
            x0, np.zeros(h.n_mem), np.zeros(h.n_v), p
        )
    )
    G_tilde = G_N @ (np.linalg.pinv(Lam, rcond=1e-10) @ Lam if task_space else np.eye(system.nu))
    G2 = G_tilde[system.actuated_rows(), :]
    return np.linalg.pinv(G2, rcond=1e-10) @ (G2 @ u_tilde)


def executed_and_predicted(h, rollout, level: str, x: np.ndarray, u_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For a level whose rollouts run on a reduced model (``rollout``, a RolloutModel): the task
    acceleration the whole hierarchy ``h`` executes at ``x`` with the mapped input v = input_map(x,
    u_r), δ + Λv, and the one the reduced hierarchy predicts at its state_map(x) with u_r,
    δ_r + Λ_r u_r."""
    h_r = rollout.hierarchy
    v = np.asarray(rollout.input_map(x, u_r)).ravel()
    x_r = np.asarray(rollout.state_map(x)).ravel()
    inner, outer = h_r.level(level), h.level(level)
    predicted = ca.Function("a", [h_r.system.x, h_r.p], [inner.delta + ca.mtimes(inner.Lambda, ca.DM(u_r))])
    executed = ca.Function("a", [h.system.x, h.p], [outer.delta + ca.mtimes(outer.Lambda, ca.DM(v))])
    a_r = np.asarray(predicted(x_r, h_r.parameter_vector())).ravel()
    return np.asarray(executed(x, h.parameter_vector())).ravel(), a_r

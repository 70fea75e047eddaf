"""iLQR: solver correctness, the hierarchy level controller, the whole problem, bad input."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from bench_crocoddyl import nspi_problem
from scipy.optimize import minimize

import nspi_sym as ns
from nspi_sym import scenarios, tasks
from nspi_sym.codegen.compile import BufferedCall, compile_function
from nspi_sym.commands.bench import bench_ilqr_iter, bind_setup
from nspi_sym.controller import closed_loop_step_function
from nspi_sym.controllers.ilqr import (
    ILQR,
    STOP_REASONS,
    ILQRSolver,
    LineSearch,
    OptimalControlProblem,
    Regularisation,
    objective_function,
)
from nspi_sym.controllers.whole_problem import simulate_whole_problem
from nspi_sym.errors import ConfigError

# crocoddyl 3.2.1's FDDP/DDP optimum of its ActionModelUnicycle problem (weights (10, 1),
# dt = 0.1, H = 100, x0 = (-1, -1, 1)), measured with benchmarks/bench_crocoddyl.py.
CROCODDYL_UNICYCLE_COST = 250.03931997320245


def unicycle_problem() -> OptimalControlProblem:
    """crocoddyl's ActionModelUnicycle as bench_crocoddyl writes it (Δt = 0.1, weights (10, 1)):
    ½‖[w_x x; w_u u]‖² per node, ½‖w_x x‖² at the end, as scalar costs (exact Hessian)."""
    return nspi_problem(0.1, 10.0, 1.0, "exact")


X0_UNICYCLE = np.array([-1.0, -1.0, 1.0])


@pytest.fixture(scope="module")
def unicycle_solver():
    return ILQRSolver(unicycle_problem(), 100, cost_tolerance=1e-12, gradient_tolerance=1e-9)


@pytest.fixture(scope="module")
def smooth_single_agent():
    """Single agent, smooth activation, from a state where the obstacle task is active."""
    setup = scenarios.get("single-agent").build("ilqr", {"activation": "smooth", "ilqr.horizon": 60})
    policy, x0 = bind_setup(setup, state=[11.0, 1.5, 1.5, 0.1])
    return setup, policy, x0


def central_differences(solver, x0, U, p, directions, h):
    out = []
    for d in directions:
        Jp = solver.rollout(x0, U + h * d, p)[1]
        Jm = solver.rollout(x0, U - h * d, p)[1]
        out.append((Jp - Jm) / (2 * h))
    return np.array(out)


# --------------------------------------------------------------------------- solver
def test_unicycle_reaches_crocoddyl_optimum(unicycle_solver):
    res = unicycle_solver.solve(X0_UNICYCLE)
    assert res.converged, res.reason
    assert abs(res.cost - CROCODDYL_UNICYCLE_COST) <= 1e-6 * CROCODDYL_UNICYCLE_COST
    assert res.iterations <= 20
    # the returned trajectory is a rollout of the returned controls
    X, J = unicycle_solver.rollout(X0_UNICYCLE, res.U)
    np.testing.assert_allclose(X, res.X, rtol=0, atol=1e-12)
    assert J == pytest.approx(res.cost, rel=1e-14)


@pytest.mark.parametrize("case", ["unicycle", "hierarchy"])
def test_backward_pass_gradient_matches_finite_differences(case, unicycle_solver, smooth_single_agent):
    rng = np.random.default_rng(3)
    if case == "unicycle":
        solver, x0, p = unicycle_solver, X0_UNICYCLE, None
        U = 0.5 * rng.standard_normal((100, 2))
        h = 1e-6
    else:
        _, policy, x0 = smooth_single_agent
        solver, p = policy.solver, policy.P
        U = 0.3 * rng.standard_normal((solver.horizon, 2))
        h = 1e-6
    g = solver.gradient(x0, U, p)
    assert np.all(np.isfinite(g))
    directions = [rng.standard_normal(U.shape) for _ in range(3)]
    e0 = np.zeros_like(U)
    e0[0, 1] = 1.0  # the first turn rate: acts through the whole horizon
    e_last = np.zeros_like(U)
    e_last[-1, 0] = 1.0
    directions += [e0, e_last]
    fd = central_differences(solver, x0, U, p, directions, h)
    adj = np.array([np.sum(g * d) for d in directions])
    np.testing.assert_allclose(adj, fd, rtol=1e-5, atol=1e-7 * max(1.0, np.max(np.abs(fd))))
    # and the independent reverse-mode AD of the rollout agrees too
    obj = objective_function(solver.problem, solver.horizon)
    J, dJ = obj(x0, U.T, solver.p if p is None else p)
    np.testing.assert_allclose(np.asarray(dJ).T, g, rtol=1e-9, atol=1e-12)
    assert float(J) == pytest.approx(solver.rollout(x0, U, p)[1], rel=1e-12)


def unicycle_residual_problem() -> OptimalControlProblem:
    """The same unicycle with its costs as residuals, r = [w_x x; w_u u] and r_H = w_x x."""
    return nspi_problem(0.1, 10.0, 1.0, "gauss_newton")


def arm_problem(gauss_newton: bool, dt=0.05, w=100.0, w_u=1.0, target=(0.3, 1.2)) -> OptimalControlProblem:
    """A planar two-link arm (unit links) steering its tip to ``target``, q⁺ = q + Δt u."""
    q, u = ca.SX.sym("q", 2), ca.SX.sym("u", 2)
    tip = ca.vertcat(ca.cos(q[0]) + ca.cos(q[0] + q[1]), ca.sin(q[0]) + ca.sin(q[0] + q[1]))
    e = tip - np.array(target)
    if gauss_newton:
        return OptimalControlProblem(
            q,
            u,
            q + dt * u,
            None,
            None,
            name="test_arm_gn",
            running_residual=math.sqrt(dt * w_u) * u,
            terminal_residual=math.sqrt(w) * e,
        )
    return OptimalControlProblem(
        q, u, q + dt * u, 0.5 * dt * w_u * ca.sumsqr(u), 0.5 * w * ca.sumsqr(e), name="test_arm"
    )


def test_residual_costs_are_the_same_costs_with_gauss_newton_hessians():
    # linear residuals: the Gauss–Newton Hessian is the exact one, so the iterates are the same
    plain = ILQRSolver(unicycle_problem(), 100, cost_tolerance=1e-12, gradient_tolerance=1e-9).solve(X0_UNICYCLE)
    res = ILQRSolver(unicycle_residual_problem(), 100, cost_tolerance=1e-12, gradient_tolerance=1e-9).solve(X0_UNICYCLE)
    assert res.iterations == plain.iterations
    np.testing.assert_allclose(res.costs, plain.costs, rtol=1e-12)
    assert abs(res.cost - CROCODDYL_UNICYCLE_COST) <= 1e-6 * CROCODDYL_UNICYCLE_COST
    # a non-linear residual: the costs are the total ones, the terminal Hessian r_xᵀr_x is
    # semi-definite where the exact one is not, and both forms reach the same optimum
    gn, exact = arm_problem(True), arm_problem(False)
    rng = np.random.default_rng(0)
    l_gn, phi_gn = gn.cost_functions()
    l_ex, phi_ex = exact.cost_functions()
    for _ in range(5):
        q, u = rng.uniform(-3, 3, 2), rng.uniform(-1, 1, 2)
        assert float(l_gn(q, u, [])) == pytest.approx(float(l_ex(q, u, [])), rel=1e-14)
        assert float(phi_gn(q, [])) == pytest.approx(float(phi_ex(q, [])), rel=1e-14)
    from nspi_sym.controllers.ilqr.passes import cost_hessian

    q = exact.x
    hess = ca.Function("h", [q], [cost_hessian(gn.terminal_cost_plain, gn.terminal_residual, q)])
    hess_exact = ca.Function("he", [q], [ca.hessian(exact.terminal_cost, q)[0]])
    far = np.array([2.5, 0.3])  # tip far from the target
    assert np.linalg.eigvalsh(np.asarray(hess(far))).min() >= -1e-12
    assert np.linalg.eigvalsh(np.asarray(hess_exact(far))).min() < -1.0
    x0 = np.array([0.1, 0.2])
    opts = {"max_iterations": 200, "cost_tolerance": 1e-13, "gradient_tolerance": 1e-9}
    a, b = ILQRSolver(gn, 30, **opts).solve(x0), ILQRSolver(exact, 30, **opts).solve(x0)
    assert a.converged and b.converged, (a.reason, b.reason)
    assert a.cost == pytest.approx(b.cost, rel=1e-10)
    np.testing.assert_allclose(a.U, b.U, atol=1e-5)


def test_cost_never_increases_across_accepted_iterations():
    """Hard activation (a jump in the cost inside the horizon): steps are still monotone."""
    setup = scenarios.get("two-agents").build("ilqr", {"ilqr.horizon": 60})
    policy, x0 = bind_setup(setup)
    solver = policy.solver
    res = solver.solve(x0, None, policy.P, max_iterations=25)
    assert len(res.costs) >= 3
    assert np.all(np.diff(res.costs) < 0), res.costs
    assert res.cost == res.costs[-1]
    assert res.reason in STOP_REASONS
    # iterate() by hand: every call leaves the cost equal or lower
    solver.start(x0, None, policy.P)
    J = solver.cost
    for _ in range(10):
        stop, a, _ = solver.iterate()
        assert solver.cost <= J
        assert (a > 0) == (solver.cost < J)
        J = solver.cost
        if stop is not None:
            break


@pytest.mark.parametrize("mode", ["box", "clamp"])
def test_input_bounds_respected(mode):
    lo, hi = np.array([-0.6, -0.4]), np.array([0.6, 0.4])
    solver = ILQRSolver(
        unicycle_problem(),
        60,
        bounds=(lo, hi),
        bounds_mode=mode,
        max_iterations=200,
        cost_tolerance=1e-13,
        gradient_tolerance=1e-8,
    )
    U0 = np.tile([3.0, -2.0], (60, 1))  # far outside: clamped by the first rollout
    res = solver.solve(X0_UNICYCLE, U0)
    assert np.all(res.U >= lo - 1e-15) and np.all(res.U <= hi + 1e-15)
    active = np.isclose(res.U, lo, atol=1e-9) | np.isclose(res.U, hi, atol=1e-9)
    assert active.any(), "the bounds should be active on this problem"
    if mode == "box":
        # the box-QP solver meets the KKT conditions: the projected gradient vanishes
        assert res.converged, res.reason
        assert np.abs(solver.gradient(X0_UNICYCLE, res.U, projected=True)).max() < 1e-4
        # and agrees with L-BFGS-B on the same bound-constrained problem
        bounds = [(lo[i % 2], hi[i % 2]) for i in range(120)]
        assert res.cost <= lbfgsb_optimum(solver.problem, 60, X0_UNICYCLE, np.zeros(0), 1e-10, bounds) * (1 + 1e-6)


def lbfgsb_optimum(problem, horizon: int, x0, p, gtol: float, bounds=None) -> float:
    """L-BFGS-B's minimum of the rollout cost J(U) of ``problem`` over ``horizon`` steps from
    x0 (U from zeros, the gradient by the compiled adjoint), with optional per-entry ``bounds``."""
    call = BufferedCall(compile_function(objective_function(problem, horizon)))

    def fun(z):
        J, dJ = call(x0, z, p)
        return float(J[0]), dJ.copy()

    options = {"maxiter": 20000, "maxfun": 40000, "ftol": 1e-15, "gtol": gtol}
    zeros = np.zeros(horizon * problem.nu)
    return minimize(fun, zeros, jac=True, method="L-BFGS-B", bounds=bounds, options=options).fun


def test_solution_quality_against_lbfgsb_without_switches():
    """Single agent, obstacle far away (no activation switch), goal by iLQR: within 1 % of L-BFGS-B."""
    setup = scenarios.get("single-agent").build(
        "ilqr", {"obstacle_centre": [1000.0, 1000.0], "ilqr.horizon": 80, "ilqr.max_iterations": 100}
    )
    policy, x0 = bind_setup(setup, state=[0.0, 0.0, 1.0, 2.5])  # heading away from the goal
    solver = policy.solver
    res = solver.solve(x0, None, policy.P)
    ref = lbfgsb_optimum(solver.problem, 80, x0, policy.P, 1e-9)
    assert res.cost <= ref * 1.01, (res.cost, ref)
    assert res.cost < res.costs[0]


def test_hard_activation_switch_gives_no_nan():
    """States on and around the obstacle task's switch: derivatives finite, solve finite."""
    setup = scenarios.get("single-agent").build("ilqr", {"ilqr.horizon": 40})
    policy, _ = bind_setup(setup)
    solver = policy.solver
    c = np.array([20.0, 0.0])
    for dist, heading in ((10.0, 0.0), (10.0 - 1e-12, 0.0), (9.0, np.pi / 2), (10.5, 0.05)):
        x0 = np.array([c[0] - dist, 0.0, 2.0, heading])
        g = solver.gradient(x0, np.zeros((40, 2)), policy.P)
        assert np.all(np.isfinite(g)), (dist, heading)
        res = solver.solve(x0, None, policy.P)
        assert np.all(np.isfinite(res.U)) and math.isfinite(res.cost)
        assert np.all(np.isfinite(res.K))


# --------------------------------------------------------------------------- controller
def test_receding_horizon_single_agent_runs_and_records():
    setup = scenarios.get("single-agent").build("ilqr", {"T": 0.3, "ilqr.horizon": 50})
    h = setup.hierarchy
    res = ns.simulate(h, setup.x0, setup.T, setup.dt, method=setup.method)
    n = int(round(setup.T / setup.dt))
    assert res.x.shape == (n + 1, 4) and np.all(np.isfinite(res.x))
    for key in ("iterations", "cost", "solve_ms", "gradient_norm", "regularisation", "converged", "stop"):
        assert res.stats[f"goal.{key}"].shape == (n,), key
        assert res.stats[f"goal.{key}"].dtype.kind in "fiu", key
    assert np.all(res.stats["goal.iterations"] >= 0)
    assert np.all(res.stats["goal.solve_ms"] > 0)
    assert "stats_goal.iterations" in res.to_npz_dict()
    # the robot accelerates toward the goal
    assert res.x[-1, 0] > 0.3 and res.x[-1, 2] > 1.0


def test_model_is_one_simulation_step_and_warm_start_shifts():
    for method in ("euler", "rk4"):
        setup = scenarios.get("single-agent").build("ilqr", {"ilqr.horizon": 30})
        setup.method = method
        policy, x0 = bind_setup(setup, state=[11.0, 1.0, 2.0, 0.0])
        u0 = policy.command(0, 0.0, x0, np.zeros(0))
        plan = policy.last
        h = setup.hierarchy
        step = BufferedCall(compile_function(closed_loop_step_function(h, method, with_defined=False)))
        x = x0.copy()
        for t in range(30):
            x_next, _, _ = step(
                x,
                np.zeros(0),
                plan.U[t],
                h.parameter_vector(),
                np.array([setup.dt]),
                np.full(2, -np.inf),
                np.full(2, np.inf),
            )
            x = x_next.copy()
            np.testing.assert_allclose(x, plan.X[t + 1], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(u0, plan.U[0])
        np.testing.assert_array_equal(policy.U[:-1], plan.U[1:])
        np.testing.assert_array_equal(policy.U[-1], plan.U[-1])


def test_level_residual_costs_give_the_same_problem_costs():
    """ILQR(running_residual=r) is L + ½‖r‖² with the Gauss–Newton Hessian: same costs as the scalar form."""
    system = ns.models.unicycle()
    position = system.select("position")
    goal = tasks.position(system, target=[1.0, 0.0])
    target = np.array([40.0, 0.0])
    w = 0.07
    scalar = ILQR(
        horizon=5, running_cost=w * ca.sumsqr(position - target), terminal_cost=ca.sumsqr(position), compile=False
    )
    residual = ILQR(
        horizon=5,
        running_residual=math.sqrt(2 * w) * (position - target),
        terminal_residual=math.sqrt(2.0) * position,
        compile=False,
    )
    problems = []
    for controller in (scalar, residual):
        h = ns.Hierarchy(system, [(goal, controller)])
        problems.append(controller.bind(h, 0).problem())
    assert not problems[0].gauss_newton and problems[1].gauss_newton
    (l_a, phi_a), (l_b, phi_b) = (prob.cost_functions() for prob in problems)
    rng = np.random.default_rng(1)
    n_p = problems[0].n_p
    assert problems[1].n_p == n_p
    for _ in range(5):
        x, u, p = rng.standard_normal(4), rng.standard_normal(2), np.abs(rng.standard_normal(n_p)) + 0.01
        assert float(l_b(x, u, p)) == pytest.approx(float(l_a(x, u, p)), rel=1e-13)
        assert float(phi_b(x, p)) == pytest.approx(float(phi_a(x, p)), rel=1e-13)
    assert float(ca.Function("L", [system.x], [residual.running_cost])(np.zeros(4))) == pytest.approx(w * 1600)
    with pytest.raises(ConfigError, match="running_residual.*column"):
        ILQR(running_residual=ca.SX.sym("r", 2, 2))
    with pytest.raises(ConfigError, match="running_cost is required"):
        ILQR(terminal_residual=position)


def test_controller_bounds_limit_the_level_input_in_closed_loop():
    system = ns.models.unicycle()
    goal = tasks.position(system, target=[5.0, 5.0])
    cost = ca.sumsqr(system.select("position") - goal.params["goal.goal"].symbol)
    ctrl = ILQR(horizon=20, alpha=0.1, running_cost=cost, terminal_cost=cost, bounds=([-0.5, -0.2], [0.5, 0.2]))
    h = ns.Hierarchy(system, [(goal, ctrl)])
    res = ns.simulate(h, [0.0, 0.0, 0.0, 0.0], 0.5, 0.05)
    # one level, N = I: the applied input is the level's input
    assert np.all(res.u >= np.array([-0.5, -0.2]) - 1e-12) and np.all(res.u <= np.array([0.5, 0.2]) + 1e-12)
    assert np.isclose(np.abs(res.u), [0.5, 0.2]).any(), "the far goal should saturate an input"


def test_bench_ilqr_iter_reports():
    out = bench_ilqr_iter("single-agent", horizon=30, repeat=3)
    assert set(out) >= {"median_ms", "iterations", "final_cost"}
    assert out["median_ms"] > 0 and out["iterations"] >= 1 and math.isfinite(out["final_cost"])


# --------------------------------------------------------------------------- whole problem
def test_whole_problem_simulation_result():
    setup = scenarios.get("two-agents").build("ilqr", {"ilqr.horizon": 40})
    res = simulate_whole_problem(setup, seed=0, T=1.0)
    assert isinstance(res, ns.SimulationResult)
    assert res.x.shape == (11, 8) and res.u.shape == (10, 4) and res.errors.shape == (11, 3)
    assert res.level_names == ["obstacle", "centroid", "spacing"]
    diag = setup.hierarchy.diagnostics_function()
    p = setup.hierarchy.parameter_vector()
    for i in (0, 5, 10):
        err, _, clear = diag(res.x[i], np.zeros(0), np.zeros(4), p)
        np.testing.assert_allclose(res.errors[i], np.asarray(err).ravel(), rtol=1e-12)
        np.testing.assert_allclose(res.clearance[i], np.asarray(clear).ravel(), rtol=1e-12)
    assert res.stats["whole.iterations"].shape == (10,)
    # the centroid moves toward the goal (40, -5)
    assert res.errors[-1, 1] < res.errors[0, 1]


def test_whole_problem_penalty_is_one_sided():
    from nspi_sym.controllers.whole_problem import whole_problem_costs

    setup = scenarios.get("single-agent").build("ilqr")
    L, _, _ = whole_problem_costs(setup, obstacle_weight=10.0)
    h = setup.hierarchy
    f = ca.Function("L", [h.system.x, h.p], [L])
    p = h.parameter_vector()
    goal_only = lambda x: 0.07 * ((x[0] - 40) ** 2 + x[1] ** 2)  # noqa: E731
    far = np.array([0.0, 0.0, 1.0, 0.0])  # 20 m from the centre: beyond the safe distance
    assert float(f(far, p)) == pytest.approx(goal_only(far))
    inside = np.array([10.0, 0.0, 1.0, np.pi])  # 10 m from the centre, heading away: still penalised
    assert float(f(inside, p)) == pytest.approx(goal_only(inside) + 10.0 * 2.0**2)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, culprit",
    [
        ({"horizon": 0}, "horizon"),
        ({"horizon": 2.5}, "horizon"),
        ({"max_iterations": 0}, "max_iterations"),
        ({"bounds": ([1.0, 0.0], [0.0, 1.0])}, "bounds"),
        ({"bounds_mode": "project"}, "bounds_mode"),
        ({"cost_tolerance": -1.0}, "cost_tolerance"),
    ],
)
def test_bad_solver_arguments(kwargs, culprit):
    args = {"horizon": 10, **kwargs}
    horizon = args.pop("horizon")
    with pytest.raises(ConfigError, match=culprit):
        ILQRSolver(unicycle_problem(), horizon, **args)


@pytest.mark.parametrize(
    "kwargs, culprit",
    [
        ({"factor": 1.0}, "regularisation.factor"),
        ({"factor": 0.5}, "regularisation.factor"),
        ({"minimum": 1e-3, "maximum": 1e-6, "initial": 1e-3}, "regularisation.maximum"),
        ({"minimum": 0.0}, "regularisation.minimum"),
        ({"initial": 1e12}, "regularisation.initial"),
        ({"factor": float("nan")}, "regularisation.factor"),
    ],
)
def test_regularisation_schedule_that_cannot_grow(kwargs, culprit):
    with pytest.raises(ConfigError, match=culprit):
        Regularisation(**kwargs)


def test_bad_line_search_and_controller_arguments():
    with pytest.raises(ConfigError, match="line_search.steps"):
        LineSearch(steps=(1.0, 2.0))
    with pytest.raises(ConfigError, match="line_search.steps"):
        LineSearch(steps=())
    x = ca.SX.sym("x")
    with pytest.raises(ConfigError, match="horizon"):
        ILQR(horizon=0, running_cost=x)
    with pytest.raises(ConfigError, match="max_iterations"):
        ILQR(max_iterations=0, running_cost=x)
    with pytest.raises(ConfigError, match="bounds"):
        ILQR(running_cost=x, bounds=(1.0, -1.0))
    with pytest.raises(ConfigError, match="alpha"):
        ILQR(alpha=0.0, running_cost=x)
    with pytest.raises(ConfigError, match="running_cost"):
        ILQR()
    # a cost in a symbol that is neither a state nor a parameter is named at bind time
    system = ns.models.unicycle()
    stray = ca.SX.sym("stray")
    goal = tasks.position(system, target=[1.0, 0.0])
    h = ns.Hierarchy(system, [(goal, ILQR(running_cost=stray * ca.sumsqr(system.select("position"))))])
    with pytest.raises(ConfigError, match="stray"):
        h.levels[0].controller.bind(h, 0)
    # a PD level is not an iLQR level
    h_pd = ns.Hierarchy(system, [(goal, ns.PD(1.0, 1.0))])
    with pytest.raises(ConfigError, match="not external"):
        ILQR(running_cost=ca.sumsqr(system.x)).bind(h_pd, 0)


def test_bad_residual_is_rejected():
    from nspi_sym.errors import ModelError

    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    with pytest.raises(ModelError, match="running_residual.*column"):
        OptimalControlProblem(x, u, x + u, None, running_residual=ca.SX.sym("r", 2, 2))
    with pytest.raises(ModelError, match="terminal_residual.*MX"):
        OptimalControlProblem(x, u, x + u, None, terminal_residual=ca.MX.sym("m"))
    with pytest.raises(ModelError, match=r"terminal_residual uses symbol\(s\) \['u'\]"):
        OptimalControlProblem(x, u, x + u, None, terminal_residual=u)


@pytest.mark.parametrize("cost, match", [(ca.SX.sym("c", 2), "scalar"), (ca.MX.sym("m"), "MX")])
def test_bad_cost_expression_is_rejected(cost, match):
    from nspi_sym.errors import ModelError

    with pytest.raises(ModelError, match=match):
        ns.ILQR(horizon=5, alpha=1.0, running_cost=cost)

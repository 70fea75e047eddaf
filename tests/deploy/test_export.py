"""Exported C controllers: built with the system compiler, run, and compared with the Python ones."""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.commands.export import export_scenario
from nspi_sym.deploy import export
from nspi_sym.deploy.binding import Options, Stats, load_controller, ptr
from nspi_sym.errors import NspiDeprecationWarning
from support.exported import build, run_example

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="needs a C compiler")


class Library:
    """The exported shared library through ctypes."""

    def __init__(self, path):
        self.lib = load_controller(path)

    def new(self, **options):
        opt = Options()
        self.lib.nspi_options_default(ctypes.byref(opt))
        for key, value in options.items():
            setattr(opt, key, value)
        ptr = self.lib.nspi_controller_new(ctypes.byref(opt))
        assert ptr
        return ptr

    def stats(self, c) -> Stats:
        st = Stats()
        assert self.lib.nspi_controller_stats(c, ctypes.byref(st)) == 0
        return st

    def step(self, c, t, x, nu):
        u = np.zeros(nu)
        x = np.ascontiguousarray(x, dtype=float)
        status = self.lib.nspi_controller_step(c, t, ptr(x), ptr(u))
        return status, u


def assert_example_matches(directory, res, sysm) -> np.ndarray:
    """The example's CSV equals ``res`` (a SimulationResult): inputs and states to 1e-9."""
    header, rows = run_example(directory)
    assert header == ["t", *sysm.state_names, *sysm.input_names]
    n = res.u.shape[0]
    assert rows.shape == (n + 1, 1 + sysm.nx + sysm.nu)
    np.testing.assert_allclose(rows[:, 0], res.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[:-1, 1 + sysm.nx :], res.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rows[:, 1 : 1 + sysm.nx], res.x, rtol=0, atol=1e-9)
    assert np.all(np.isnan(rows[-1, 1 + sysm.nx :]))
    return rows


# ------------------------------------------------------------------------------------------ PD
@pytest.fixture(scope="module")
def pd_project(tmp_path_factory):
    out = export_scenario("single-agent", "pd", tmp_path_factory.mktemp("pd") / "c")
    build(out)
    return out


@pytest.mark.slow
def test_pd_example_matches_simulate(pd_project):
    setup = scenarios.get("single-agent").build("pd")
    res = ns.simulate(setup.hierarchy, setup.x0, setup.T, setup.dt, params=setup.params)
    assert_example_matches(pd_project, res, setup.hierarchy.system)


@pytest.mark.slow
def test_pd_finite_difference_memory_and_parameters(tmp_path):
    """A finite-difference PD (controller memory) with a parameter changed by name."""
    setup = scenarios.get("single-agent").build("pd", {"derivative": "finite_difference", "goal": [30.0, 5.0]})
    h = setup.hierarchy
    out = export(h, tmp_path / "c", x0=setup.x0, T=1.0, dt=setup.dt, params=setup.params)
    build(out)
    res = ns.simulate(h, setup.x0, 1.0, setup.dt, params={"goal.goal": [30.0, 5.0]})
    lib = Library(out / "libnspi_controller.so")
    c = lib.new()
    goal = np.array([30.0, 5.0])
    assert lib.lib.nspi_controller_set_param(c, b"goal.goal", ptr(goal), 2) == 0
    x = setup.x0.copy()
    for i in range(res.u.shape[0]):
        status, u = lib.step(c, i * setup.dt, res.x[i], h.system.nu)
        assert status == 0
        np.testing.assert_allclose(u, res.u[i], rtol=0, atol=1e-9)
    lib.lib.nspi_controller_free(c)
    del x


@pytest.mark.slow
def test_status_codes(pd_project):
    lib = Library(pd_project / "libnspi_controller.so")
    c = lib.new()
    value = np.array([1.0, 2.0])
    assert lib.lib.nspi_controller_set_param(c, b"goal.goal", ptr(value), 3) == -2  # wrong size
    assert lib.lib.nspi_controller_set_param(c, b"no.such", ptr(value), 2) == -3  # unknown name
    assert lib.lib.nspi_controller_set_param(c, b"goal.goal", ptr(np.array([1.0, np.nan])), 2) == -4
    assert lib.lib.nspi_controller_set_param(None, b"goal.goal", ptr(value), 2) == -1
    got = np.zeros(2)
    assert lib.lib.nspi_controller_get_param(c, b"goal.goal", ptr(got), 2) == 0
    np.testing.assert_array_equal(got, [40.0, 0.0])  # the failed calls changed nothing
    # the scenario's names (nspi show) are aliases of the parameters they set
    assert lib.lib.nspi_controller_set_param(c, b"goal", ptr(np.array([30.0, 5.0])), 2) == 0
    assert lib.lib.nspi_controller_get_param(c, b"goal.goal", ptr(got), 2) == 0
    np.testing.assert_array_equal(got, [30.0, 5.0])
    kp = np.zeros(1)
    assert lib.lib.nspi_controller_get_param(c, b"obstacle_kp", ptr(kp), 1) == 0 and kp[0] == 3.0
    assert lib.lib.nspi_controller_set_param(c, b"samples", ptr(kp), 1) == -3  # structural: no alias
    assert lib.lib.nspi_controller_set_param(c, b"goal", ptr(np.array([40.0, 0.0])), 2) == 0
    status, u = lib.step(c, 0.0, [0.0, np.inf, 1.0, 0.0], 2)
    assert status == -4
    status, _ = lib.step(c, math.nan, [0.0, 0.0, 1.0, 0.0], 2)
    assert status == -4
    assert lib.lib.nspi_controller_step(c, 0.0, None, ptr(u)) == -1
    status, u = lib.step(c, 0.0, [0.0, 0.0, 1.0, 0.0], 2)
    assert status == 0 and np.all(np.isfinite(u))
    lib.lib.nspi_controller_free(c)


def test_bad_export_arguments(tmp_path):
    setup = scenarios.get("single-agent").build("pd")
    h = setup.hierarchy

    # the deprecated controller argument (export(h, kind, out_dir)) is still checked against the hierarchy
    def deprecated():
        return pytest.warns(NspiDeprecationWarning, match=r"export\(hierarchy, '\w+', out_dir, \.\.\.\) is deprecated")

    with deprecated(), pytest.raises(ns.ConfigError, match="exactly one external level.*controller='pd'"):
        export(h, "pi", tmp_path, x0=setup.x0, T=1.0, dt=0.01)
    with deprecated(), pytest.raises(ns.ConfigError, match="must be one of"):
        export(h, "mpc", tmp_path, x0=setup.x0, T=1.0, dt=0.01)
    with pytest.raises(ns.ConfigError, match="whole number of steps"):
        export(h, tmp_path, x0=setup.x0, T=1.005, dt=0.01)
    with pytest.raises(ns.ModelError, match="x0 has 3 entries"):
        export(h, tmp_path, x0=[0.0, 0.0, 1.0], T=1.0, dt=0.01)
    with pytest.raises(ns.ConfigError, match="unknown parameter"):
        export(h, tmp_path, x0=setup.x0, T=1.0, dt=0.01, params={"goal.gaol": [1.0, 2.0]})
    with pytest.raises(ns.ConfigError, match="aliases: 'g' -> 'nope', which is not a parameter"):
        export(h, tmp_path, x0=setup.x0, T=1.0, dt=0.01, aliases={"g": "nope"})
    with pytest.raises(ns.ConfigError, match="'goal.goal' is already the name of another parameter"):
        export(h, tmp_path, x0=setup.x0, T=1.0, dt=0.01, aliases={"goal.goal": "obstacle.centre"})
    pi = scenarios.get("single-agent").build("pi").hierarchy
    with deprecated(), pytest.raises(ns.ConfigError, match="controller='pd' but level"):
        export(pi, "pd", tmp_path, x0=setup.x0, T=1.0, dt=0.01)


@pytest.mark.slow
def test_cli_export(tmp_path, capsys):
    from nspi_sym.cli import main

    assert main(["export", "single-agent", "--controller", "pd", "--set", "T=0.5", "--out", str(tmp_path / "c")]) == 0
    assert "make -C" in capsys.readouterr().out
    build(tmp_path / "c")
    _, rows = run_example(tmp_path / "c")
    assert rows.shape[0] == 51
    assert main(["export", "single-agent", "--controller", "pd", "--preset", "nope", "--out", str(tmp_path / "d")]) == 2
    assert (
        "has no preset 'nope'; known presets: ['defaults', 'paper', 'realtime', 'recommended']"
        in capsys.readouterr().err
    )


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake")
def test_cmake_build(pd_project, tmp_path):
    build_dir = tmp_path / "build"
    for cmd in (["cmake", "-S", str(pd_project), "-B", str(build_dir)], ["cmake", "--build", str(build_dir)]):
        proc = subprocess.run(cmd, check=False, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    _, rows = run_example(build_dir)
    _, ref = run_example(pd_project)
    np.testing.assert_allclose(rows, ref, rtol=0, atol=1e-12, equal_nan=True)


# ------------------------------------------------------------------------------------------ PI
def pi_setup(**values):
    """The single agent with a small PI level on the shared Philox generator."""
    base = {"pi.samples": 64, "pi.horizon": 10, "T": 0.5}
    setup = scenarios.get("single-agent").build("pi", {**base, **values})
    level = setup.hierarchy.external_levels[0]
    level.controller.rng = "philox"
    level.controller.seed = 2**63 + 11
    level.controller.block = 4  # blocks that do not divide the horizon exercise the masks
    return setup


@pytest.mark.slow
@pytest.mark.parametrize(
    "values",
    [
        {},
        {"pi.importance_sampling": True},
        {"pi.horizon": 0, "T": 0.3},
        {"pi.horizon": 0, "T": 0.3, "pi.importance_sampling": True},
    ],
    ids=["receding", "receding-importance-sampling", "shrinking", "shrinking-importance-sampling"],
)
def test_pi_example_matches_python_sampler(tmp_path, values):
    setup = pi_setup(**values)
    h = setup.hierarchy
    out = export(h, tmp_path / "c", x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)
    build(out)
    res = ns.simulate(h, setup.x0, setup.T, setup.dt, params=setup.params)
    rows = assert_example_matches(out, res, h.system)
    assert np.abs(rows[:-1, 1 + h.system.nx :]).max() > 0.05  # the PI input is not trivially zero


@pytest.mark.slow
def test_pi_threads_and_status(tmp_path):
    """A threaded build gives the single-threaded inputs; the shrinking horizon ends at T; ESS is reported."""
    setup = pi_setup(**{"pi.horizon": 0, "T": 0.1, "pi.samples": 600})  # three chunks of 256: three workers
    h = setup.hierarchy
    out = export(h, tmp_path / "c", x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)
    build(out, "NSPI_THREADS=1")
    res = ns.simulate(h, setup.x0, setup.T, setup.dt, params=setup.params)
    lib = Library(out / "libnspi_controller.so")
    for threads in (1, 3):
        c = lib.new(threads=threads)
        for i in range(res.u.shape[0]):
            status, u = lib.step(c, i * setup.dt, res.x[i], h.system.nu)
            assert status == 0
            np.testing.assert_allclose(u, res.u[i], rtol=0, atol=1e-9)
        st = lib.stats(c)
        assert st.steps == res.u.shape[0] and st.horizon == 1 and 1.0 <= st.ess <= 600.0 + 1e-9
        assert st.threads == threads
        np.testing.assert_allclose(st.ess, res.stats["goal.ess"][-1], rtol=1e-9)
        status, _ = lib.step(c, setup.T, res.x[-1], h.system.nu)
        assert status == -5  # past the final time of the shrinking horizon
        lib.lib.nspi_controller_free(c)
    # the shrinking horizon's buffers hold the exported T: a longer one is refused
    assert not lib.lib.nspi_controller_new(ctypes.byref(_options(lib, T=1.0)))
    shorter = lib.lib.nspi_controller_new(ctypes.byref(_options(lib, T=0.05)))
    assert shorter
    lib.lib.nspi_controller_free(shorter)


# ------------------------------------------------------------------------------------------ iLQR
@pytest.mark.slow
@pytest.mark.parametrize("bounds", [None, ([-1.5, -0.4], [1.5, 0.4])], ids=["free", "box-bounds"])
def test_ilqr_example_matches_python_solver(tmp_path, bounds):
    """Off the symmetry axis, through the obstacle's activation: every stop rule is exercised."""
    setup = scenarios.get("single-agent").build("ilqr", {"ilqr.horizon": 30, "T": 2.0, "start": [8.0, 1.5, 3.0, 0.2]})
    h = setup.hierarchy
    h.external_levels[0].controller.bounds = bounds
    out = export(h, tmp_path / "c", x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)
    build(out)
    res = ns.simulate(h, setup.x0, setup.T, setup.dt, params=setup.params)
    assert_example_matches(out, res, h.system)
    stops = set(res.stats["goal.stop"].tolist())
    assert len(stops) >= 2 and res.stats["goal.iterations"].max() > 3
    assert res.activation[:, 0].max() == 1.0  # the obstacle level switched on on the way
    lib = Library(out / "libnspi_controller.so")
    c = lib.new()
    for i in range(5):
        status, u = lib.step(c, i * setup.dt, res.x[i], h.system.nu)
        assert status == 0
        np.testing.assert_allclose(u, res.u[i], rtol=0, atol=1e-9)
        st = lib.stats(c)
        assert st.iterations == res.stats["goal.iterations"][i] and st.stop == res.stats["goal.stop"][i]
        np.testing.assert_allclose(st.min_cost, res.stats["goal.cost"][i], rtol=1e-9)
    lib.lib.nspi_controller_free(c)


def test_ilqr_refuses_initial_noise(tmp_path):
    setup = scenarios.get("single-agent").build("ilqr", {"ilqr.initial_noise": 0.1})
    with pytest.raises(ns.ConfigError, match="initial_noise=0.1"):
        export(setup.hierarchy, tmp_path, x0=setup.x0, T=setup.T, dt=setup.dt)


def test_pi_refuses_smoothing(tmp_path):
    setup = pi_setup(smoothing="savgol")
    with pytest.raises(ns.ConfigError, match="smoothing=.*export with smoothing=None"):
        export(setup.hierarchy, tmp_path, x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)


def test_pi_refuses_float32_rollouts(tmp_path):
    setup = pi_setup(**{"sampler.precision": "float32"})
    with pytest.raises(ns.ConfigError, match="precision='float32'.*export with precision='float64'"):
        export(setup.hierarchy, tmp_path, x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)


@pytest.mark.slow
def test_pi_rollouts_clip_to_the_exported_input_limits(tmp_path):
    """With input limits the exported rollouts clip like the Python sampler's (and the plant's)."""
    setup = pi_setup()
    h = setup.hierarchy
    lo, hi = np.array([-0.3, -0.1]), np.array([0.3, 0.1])
    out = export(h, tmp_path / "c", x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)
    build(out)
    res = ns.simulate(h, setup.x0, setup.T, setup.dt, params=setup.params, input_limits=(lo, hi))
    assert np.any(np.isclose(np.abs(res.u), hi))  # the limits bind
    lib = Library(out / "libnspi_controller.so")
    c = lib.new(u_min=lo.ctypes.data, u_max=hi.ctypes.data)
    for i in range(res.u.shape[0]):
        status, u = lib.step(c, i * setup.dt, res.x[i], h.system.nu)
        assert status == 0
        np.testing.assert_allclose(u, res.u[i], rtol=0, atol=1e-9)
    lib.lib.nspi_controller_free(c)


@pytest.mark.slow
def test_input_limits_option(pd_project):
    """u clipped to [u_min, u_max] after the projection, as simulate(input_limits=...) does."""
    setup = scenarios.get("single-agent").build("pd")
    lo, hi = np.array([-0.5, -0.2]), np.array([0.8, 0.2])
    res = ns.simulate(setup.hierarchy, setup.x0, 3.0, setup.dt, params=setup.params, input_limits=(lo, hi))
    lib = Library(pd_project / "libnspi_controller.so")
    c = lib.new(u_min=lo.ctypes.data, u_max=hi.ctypes.data)
    for i in range(res.u.shape[0]):
        status, u = lib.step(c, i * setup.dt, res.x[i], 2)
        assert status == 0
        np.testing.assert_allclose(u, res.u[i], rtol=0, atol=1e-9)
    assert np.any(res.u[:, 0] == hi[0])  # the limit was active
    lib.lib.nspi_controller_free(c)
    bad = lib.lib.nspi_controller_new(ctypes.byref(_options(lib, u_min=hi.ctypes.data, u_max=lo.ctypes.data)))
    assert not bad  # u_min > u_max: refused
    assert not lib.lib.nspi_controller_new(ctypes.byref(_options(lib, dt=0.0)))


def _options(lib, **values) -> Options:
    opt = Options()
    lib.lib.nspi_options_default(ctypes.byref(opt))
    for key, value in values.items():
        setattr(opt, key, value)
    return opt


# ------------------------------------------------------------------------------------------ memory
from support import DATA, ROOT  # noqa: E402


@pytest.fixture(scope="module")
def small_projects(tmp_path_factory, pd_project):
    """PD, PI (importance sampling, so every buffer is used) and iLQR projects, built."""
    root = tmp_path_factory.mktemp("memory")
    pi = pi_setup(**{"pi.importance_sampling": True})
    ilqr = scenarios.get("single-agent").build("ilqr", {"ilqr.horizon": 20, "T": 2.0, "start": [8.0, 1.5, 3.0, 0.2]})
    out = {"pd": pd_project}
    for kind, setup in (("pi", pi), ("ilqr", ilqr)):
        out[kind] = export(setup.hierarchy, root / kind, x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)
        build(out[kind])
    return out


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/status").exists() or shutil.which("cc") is None, reason="needs Linux and cc")
@pytest.mark.parametrize("kind,steps", [("pd", 300), ("pi", 50), ("ilqr", 200)])
def test_step_allocates_nothing_and_free_releases_everything(small_projects, tmp_path, kind, steps):
    """Through ctypes, with malloc/calloc/realloc/free counted (tests/data/alloc_counter.c, preloaded)."""
    shim = tmp_path / "alloc_counter.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", str(DATA / "alloc_counter.c"), "-o", str(shim)], check=True)
    lib = small_projects[kind] / "libnspi_controller.so"
    env = {**os.environ, "LD_PRELOAD": str(shim)}
    proc = subprocess.run(
        [sys.executable, str(DATA / "alloc_driver.py"), str(lib), str(shim), str(steps), "0.01", "4", "2"],
        check=False,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    allocs_new, frees_new, bytes_new, allocs_step, frees_step, allocs_free, frees_free, bytes_left, rss = map(
        int, proc.stdout.split()
    )
    assert allocs_new >= 1 and bytes_new > 0  # the counter sees the allocations of nspi_controller_new
    assert frees_new == 0
    assert allocs_step == 0 and frees_step == 0  # nothing allocated or freed in any step
    assert allocs_free == 0 and frees_free == allocs_new and bytes_left == 0  # free releases everything
    assert rss < 1024  # kB: the process does not grow over the steps


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
@pytest.mark.parametrize("kind", ["pd", "pi", "ilqr"])
def test_example_is_clean_under_valgrind(small_projects, kind):
    """No invalid read or write, no use of uninitialised memory, no leak, in the whole closed loop."""
    proc = subprocess.run(
        [
            "valgrind",
            "--error-exitcode=3",
            "--leak-check=full",
            "--errors-for-leak-kinds=all",
            "--show-leak-kinds=all",
            str(small_projects[kind] / "example"),
        ],
        check=False,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "All heap blocks were freed" in proc.stderr


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("g++") is None, reason="needs a C++ compiler")
def test_cpp_control_loop_example(pd_project, tmp_path):
    """examples/export_control_loop.cpp builds against the exported library and ends where the example does."""
    source = ROOT / "examples" / "export_control_loop.cpp"
    exe = tmp_path / "loop"
    subprocess.run(
        [
            "g++",
            "-std=c++17",
            "-O2",
            "-Wall",
            "-I",
            str(pd_project),
            str(source),
            str(pd_project / "libnspi_controller.a"),
            "-lm",
            "-o",
            str(exe),
        ],
        check=True,
    )
    out = subprocess.run([str(exe), "--fast"], check=True, capture_output=True, text=True).stdout
    _, rows = run_example(pd_project)
    final = [float(v) for v in out.split("x =")[1].split(";")[0].split()]
    np.testing.assert_allclose(final, rows[-1, 1:5], rtol=1e-5)

"""The work model of benchmarks/bench_pi_step.py: instruction classes and the vector peak."""

from __future__ import annotations

import bench_pi_step as bench  # noqa: E402
import casadi as ca
import pytest


def test_instructions_are_counted_by_class():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    f = ca.Function("f", [x, y], [x / y + ca.sin(x) * y, ca.sqrt(ca.fmax(x, 2.0))])
    counts = bench.instruction_profile(f)
    # inputs x, y, constant 2, two outputs; /, sin, sqrt, fmax; * and +
    assert counts == {
        "memory": 5,
        "divide": 1,
        "sqrt": 1,
        "transcendental": 1,
        "select": 1,
        "arithmetic": 2,
        "total": 11,
    }
    assert f.n_instructions() == counts["total"]
    assert bench.instruction_profile(f, f)["divide"] == 2


def test_vector_peak_scales_with_threads_lanes_and_ports():
    one = bench.vector_peak(1)
    if one["lane_ops_per_s"] is None:
        pytest.skip("this machine reports no clock in /proc/cpuinfo")
    two = bench.vector_peak(2, lanes=16, ports=1)
    assert one["lane_ops_per_s"] == one["mhz"] * 1e6 * 8 * 2
    assert two["lane_ops_per_s"] == 2 * one["mhz"] * 1e6 * 16


def test_rounds_time_bursts_of_every_call_in_alternating_order():
    seen = []
    calls = {name: (lambda name=name: seen.append(name)) for name in "ab"}
    wall, cpu = bench.timings_rounds(calls, 3, burst=2)
    assert "".join(seen) == "aaabbb" + "bbbaaa" + "aaabbb"  # one untimed and two timed calls each
    for times in (wall, cpu):
        assert {k: len(v) for k, v in times.items()} == {"a": 6, "b": 6}
        assert all(t >= 0 for v in times.values() for t in v)


def test_the_timed_calls_rollout_times_are_picked_out():
    class Policy:
        stats = {"rollout_ms": [99.0, 0.0, 1.0, 2.0, 3.0, 10.0, 11.0, 12.0, 13.0]}  # a call before, 2 rounds

    assert bench.timed_rollouts(Policy(), 2).tolist() == [1.0, 2.0, 3.0, 11.0, 12.0, 13.0]

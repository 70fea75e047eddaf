"""What stepping a hierarchy through :class:`nspi_sym.Controller` costs against the bare loop.

The bare loop is the inner loop :func:`nspi_sym.simulate` ran before it became a loop of
``Controller.step`` and a plant: the external levels' ``command`` and one compiled closed-loop
step function (input, PD memory and next state). The controller loop is ``Controller.step``
(the same calls plus the measurement check, the step-time record and copies) and the default
plant's step. Both run the same hierarchy from the same start for ``--steps`` steps, in
``--rounds`` interleaved rounds; recorded: the median time per step of each and their ratio.
Target: the controller adds at most 5 % to a PI step. What it adds is read off the PD case,
where the step (tens of µs) is too cheap to hide it; the PI rows' ratios are within noise.

    python benchmarks/bench_controller_step.py [--steps 200 --rounds 5]
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np
from results_io import RESULTS, write_results

TARGET = 1.05
CASES = {
    "single-agent PI (M = 1000, H = 50)": ("single-agent", "pi", {"pi.samples": 1000, "pi.horizon": 50}),
    "two-agents PI (recommended)": ("two-agents", "pi", {}),
    "single-agent PD": ("single-agent", "pd", {}),
}


def bare_loop(setup, steps: int) -> float:
    """Seconds per step of the loop simulate() ran before the controller (policies + one call)."""
    from nspi_sym.codegen.compile import BufferedCall, compile_function
    from nspi_sym.controller import closed_loop_step_function, parameter_values

    h = setup.hierarchy
    p = parameter_values(h, setup.params, setup.dt)
    step = BufferedCall(compile_function(closed_loop_step_function(h, setup.method)))
    x = np.asarray(setup.x0, dtype=float)
    mem = h.initial_memory(x, p)
    v = np.zeros(h.n_v)
    lo, hi = np.full(h.system.nu, -np.inf), np.full(h.system.nu, np.inf)
    dt = np.array([setup.dt])
    policies = []
    streams = np.random.SeedSequence(0).spawn(max(1, len(h.external_levels)))
    for e, stream in zip(h.external_levels, streams):
        pol = e.controller.bind(h, e.index)
        pol.reset(x0=x, mem=mem, t0=0.0, T=steps * setup.dt, dt=setup.dt, p=p, rng=np.random.default_rng(stream),
                  method=setup.method, input_limits=(lo, hi))  # fmt: skip
        policies.append((e, pol))
    start = time.perf_counter()
    for i in range(steps):
        for e, pol in policies:
            v[e.external_slice] = pol.command(i, i * setup.dt, x, mem, v=v)
        x_next, _, mem_next, _ = step(x, mem, v, p, dt, lo, hi)
        x, mem = x_next.copy(), mem_next.copy()
    elapsed = time.perf_counter() - start
    for _, pol in policies:
        getattr(pol, "close", lambda: None)()
    return elapsed / steps


def controller_loop(setup, steps: int) -> float:
    """Seconds per step of Controller.step and the default (design-model) plant."""
    import nspi_sym as ns
    from nspi_sym.simulate import ModelPlant

    h = setup.hierarchy
    with ns.Controller(h, dt=setup.dt, params=setup.params, seed=0, method=setup.method) as ctrl:
        plant = ModelPlant(ctrl)
        x = plant.reset(setup.x0)
        ctrl.reset(x, T=steps * setup.dt)
        start = time.perf_counter()
        for i in range(steps):
            x = plant.step(ctrl.step(i * setup.dt, x), setup.dt)
        return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from nspi_sym.campaigns.provenance import machine, versions
    from nspi_sym.campaigns.trial import build_setup

    rows = []
    for label, (scenario, controller, overrides) in CASES.items():
        setup = build_setup(scenario, controller, {"T": args.steps * 0.1, **overrides})
        setup.T = args.steps * setup.dt
        bare, wrapped = [], []
        for r in range(args.rounds):  # interleaved, the order alternating, so both see the same load
            if r % 2:
                wrapped.append(controller_loop(setup, args.steps))
                bare.append(bare_loop(setup, args.steps))
            else:
                bare.append(bare_loop(setup, args.steps))
                wrapped.append(controller_loop(setup, args.steps))
        b, c = float(np.median(bare)) * 1e3, float(np.median(wrapped)) * 1e3
        rows.append(
            {"case": label, "bare_ms_per_step": b, "controller_ms_per_step": c, "ratio": c / b, "added_ms": c - b}
        )
        print(f"{label}: bare {b:.4g} ms, controller {c:.4g} ms per step, ratio {c / b:.3f}")
    data = {
        "what": "per-step time of Controller.step + the design plant vs the bare closed loop (medians of interleaved rounds)",
        "steps": args.steps,
        "rounds": args.rounds,
        "target_ratio": TARGET,
        "rows": rows,
        # what the controller adds, measured where the step is too cheap to hide it (PD only),
        # as a fraction of each PI step: the PI rows' own ratios are within the machine's noise
        "added_ms_per_step": rows[-1]["added_ms"],
        "added_fraction_of_pi_step": {r["case"]: rows[-1]["added_ms"] / r["bare_ms_per_step"] for r in rows[:-1]},
        "met": all(rows[-1]["added_ms"] <= (TARGET - 1) * r["bare_ms_per_step"] for r in rows[:-1]),
        "machine": machine(),
        "versions": versions(),
        "load": os.getloadavg(),
    }
    write_results(RESULTS / "controller_step.json", data)


if __name__ == "__main__":
    main()

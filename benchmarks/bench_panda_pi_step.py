"""One path-integral control step on ``panda-reach``, compiled sampler vs a Python + Pinocchio loop.

Ours: the scenario's PI level (M = ``--samples`` rollouts of H = ``--horizon`` steps of the whole
four-level hierarchy, ``--threads`` sampler threads, the scenario's importance sampling),
bound and reset at the start state; the median over ``--steps`` consecutive control steps of
``policy.command`` (rollouts, weights, update), after one warm-up step.

Reference (:mod:`panda_reference`): the same rollouts in a Python loop over samples and steps
that calls Pinocchio (``crba``, frame kinematics and Jacobians, ``aba``) and NumPy for the
hierarchy's algebra. Its cost of ``--check`` rollouts, with the noise the compiled sampler
drew and the nominal input it used, must equal the sampler's S_j to 1e-8 (relative, scaled
by max(|S|, 1)). Its time per control step is the mean time per rollout × M (a full M-sample
Python step would take minutes).

Both precisions of the rollouts are timed (``PathIntegral(precision=...)``): float64, whose costs
must match the reference to 1e-8, and float32, whose costs differ by float rounding (reported).

Needs ``pip install pin example-robot-data`` (dev dependencies); without them it says so and
exits with status 0.

    python benchmarks/bench_panda_pi_step.py [--samples 1000 --horizon 50 --threads 2 --steps 5 --check 4]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from results_io import RESULTS, Run, requires, write_results

TOL = 1e-8


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--horizon", type=int, default=50)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=5, help="timed control steps (after one warm-up)")
    ap.add_argument("--check", type=int, default=4, help="rollouts recomputed by the reference")
    ap.add_argument("--out", default=str(RESULTS / "panda_pi_step.json"))
    args = ap.parse_args(argv)
    run = Run()
    if not requires("bench_panda_pi_step", "pinocchio", hint="pip install pin"):  # the reference needs it
        return 0
    from panda_reference import panda_reach_reference

    from nspi_sym.campaigns.trial import build_setup
    from nspi_sym.scenarios import panda_reach

    H = args.horizon
    runs = {}
    for precision in ("float64", "float32"):
        overrides = {
            "pi.samples": args.samples,
            "pi.horizon": H,
            "sampler.threads": args.threads,
            "sampler.precision": precision,
        }
        setup = build_setup("panda-reach", "pi", overrides)
        values = panda_reach.SCENARIO.values(overrides)
        h = setup.hierarchy
        level = next(e for e in h.levels if e.external_slice is not None)
        ctrl = level.controller
        policy = ctrl.bind(h, level.index)
        p = h.params.vector(setup.params)
        n_steps = int(round(setup.T / setup.dt))
        mem0 = np.zeros(h.n_mem)
        policy.reset(x0=setup.x0, mem=mem0, t0=0.0, T=setup.T, dt=setup.dt, p=p, rng=np.random.default_rng(0))
        times = []
        for k in range(args.steps + 1):
            nominal = policy.nominal.copy()  # the nominal input of this step's rollouts
            t0 = time.perf_counter()
            policy.command(k, k * setup.dt, setup.x0, mem0)
            times.append(time.perf_counter() - t0)
        policy.close()
        # the last step's rollouts, recomputed by the reference from the same noise and nominal input
        ref = panda_reach_reference(setup, values)
        L = policy.L
        noise = policy.noise_all  # (groups, steps, n_u, lanes), float32 normals
        worst, ref_times = 0.0, []
        for j in np.linspace(0, args.samples - 1, args.check).astype(int):
            eps = np.asarray(noise[j // L, :H, : h.system.nu, j % L], dtype=float)
            t0 = time.perf_counter()
            S_ref = ref.rollout_cost(
                setup.x0, eps, nominal[:H], setup.dt, ctrl.noise, ctrl.alpha, ctrl.importance_sampling, ctrl.cost_timing
            )
            ref_times.append(time.perf_counter() - t0)
            S = float(policy.S[j])
            worst = max(worst, abs(S_ref - S) / max(abs(S), 1.0))
        runs[precision] = {
            "ms_per_step_median": float(np.median(times[1:]) * 1e3),
            "ms_per_step_all": [t * 1e3 for t in times],
            "rollout_cost_max_relative_difference": worst,
            "ref_times": ref_times,
            "backend": policy.backend,
        }
    ours_ms = runs["float64"]["ms_per_step_median"]
    worst = runs["float64"]["rollout_cost_max_relative_difference"]
    ref_times = runs["float64"].pop("ref_times") + runs["float32"].pop("ref_times")
    f32_ms = runs["float32"]["ms_per_step_median"]
    ref_ms = float(np.mean(ref_times) * args.samples * 1e3)
    result = {
        "scenario": "panda-reach",
        "samples": args.samples,
        "horizon": H,
        "threads": args.threads,
        "backend": runs["float64"]["backend"],
        "ms_per_step_median": ours_ms,
        "ms_per_step_all": runs["float64"]["ms_per_step_all"],
        "float32": {**runs["float32"], "speedup_vs_reference": ref_ms / f32_ms},
        "derivatives": values["derivatives"],
        "reference": {
            "what": "Python loop per sample and step: pin.crba, frame kinematics, pin.aba; NumPy hierarchy",
            "ms_per_rollout_mean": float(np.mean(ref_times) * 1e3),
            "ms_per_step_extrapolated": ref_ms,
            "rollouts_checked": args.check,
        },
        "rollout_cost_max_relative_difference": worst,
        "speedup_vs_reference": ref_ms / ours_ms,
        "targets": {"ms_per_step_max": 50.0, "speedup_min": 10.0, "cost_difference_max": TOL},
        "pass": bool(ours_ms <= 50.0 and ref_ms / ours_ms >= 10.0 and worst <= TOL),
        "pass_float32": bool(f32_ms <= 50.0 and ref_ms / f32_ms >= 10.0),
        "steps_in_trial": n_steps,
        **run.record(),
    }
    write_results(args.out, result)
    print(
        f"panda-reach PI step, M = {args.samples}, H = {H}, {args.threads} threads: {ours_ms:.1f} ms (median); "
        f"Python + Pinocchio reference {ref_ms:.0f} ms ({ref_ms / ours_ms:.0f}x); rollout costs agree to {worst:.1e}; "
        f"float32 rollouts {f32_ms:.1f} ms, costs within "
        f"{runs['float32']['rollout_cost_max_relative_difference']:.1e} of the reference"
    )
    if worst > TOL:
        print(f"bench_panda_pi_step: rollout costs differ by {worst:.2e} > {TOL:g}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

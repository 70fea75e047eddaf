"""``nspi bench KIND ...``: time one control step of a controller and print JSON.

Kinds: ``pi-step`` (one full path-integral control step: noise, rollouts, weights, input) and
``ilqr-iter`` (one iLQR iteration of the receding-horizon problem).
"""

from __future__ import annotations

import json

from nspi_sym import scenarios

from ._common import add_set_option, overrides


def register(sub) -> None:
    p = sub.add_parser("bench", help="time one controller step (JSON)")
    p.add_argument("kind", choices=["pi-step", "ilqr-iter"])
    p.add_argument("--scenario", default="single-agent", help=f"one of {scenarios.names()}")
    p.add_argument("--samples", type=int, default=None, help="path integral: samples M")
    p.add_argument("--horizon", type=int, default=100, help="rollout / iLQR horizon H (steps)")
    p.add_argument("--repeat", type=int, default=20, help="timed repetitions")
    p.add_argument("--state", default=None, help="comma-separated state to start from (default: the scenario's start)")
    p.add_argument("--threads", type=int, default=0, help="sampler threads (0 = all cores)")
    p.add_argument("--json", action="store_true", help="print JSON only")
    add_set_option(p)
    p.set_defaults(func=main)


def main(args) -> int:
    state = None if args.state is None else [float(v) for v in args.state.split(",")]
    if args.kind == "pi-step":
        from nspi_sym.path_integral import bench_pi_step

        result = bench_pi_step(args.scenario, samples=args.samples, horizon=args.horizon, repeat=args.repeat,
                               state=state, threads=args.threads or None, overrides=overrides(args))
    else:
        from nspi_sym.ilqr import bench_ilqr_iter

        result = bench_ilqr_iter(args.scenario, horizon=args.horizon, repeat=args.repeat, state=state,
                                 overrides=overrides(args))
    print(json.dumps(result, indent=None if args.json else 2))
    return 0

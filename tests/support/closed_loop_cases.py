"""The closed loops whose numbers are pinned (tests/core/test_simulate_pinned.py): (scenario, controller, overrides, seed)."""

CASES = [
    ("single-agent", "pd", {"T": 2.0}, 0),
    ("single-agent", "pi", {"T": 1.0, "pi.samples": 200}, 3),
    ("single-agent", "pi", {"T": 0.5, "pi.samples": 128, "pi.ess_target": 0.2, "pi.horizon": 20}, 1),
    ("two-agents", "pi", {"pi.samples": 300, "T": 2.0}, 3),
    ("two-agents", "ilqr", {"T": 1.0}, 0),
    ("two-agents", "ilqr-whole", {"T": 1.0}, 0),
    ("single-agent", "ilqr-whole", {"T": 0.5, "ilqr.initial_noise": 0.1}, 7),
    ("two-agents", "mppi", {"T": 1.0, "mppi.samples": 128}, 2),
    ("planar-arm", "pd", {}, 0),
    ("platoon", "pi", {"T": 0.5, "pi.samples": 64}, 4),
    ("panda-reach", "pd", {"T": 0.4}, 0),
]

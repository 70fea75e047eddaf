"""Robot models shipped with nspi_sym, each a :class:`ControlAffineSystem`.

Units: positions in m, angles in rad, speeds in m/s, accelerations in m/s², turn rates in rad/s.
"""

from __future__ import annotations

import casadi as ca

from .errors import ModelError
from .system import ControlAffineSystem


def unicycle(name: str = "unicycle") -> ControlAffineSystem:
    """The paper's dynamic unicycle, eq. (unicycle).

    x = [p_x, p_y, s, θ], u = [a, ω]; ṗ_x = s cos θ, ṗ_y = s sin θ, ṡ = a, θ̇ = ω.
    Configuration q = [p_x, p_y, θ]. Groups: position, speed, heading.
    """
    px, py, s, th = (ca.SX.sym(n) for n in ("px", "py", "s", "theta"))
    a, w = ca.SX.sym("a"), ca.SX.sym("omega")
    x = ca.vertcat(px, py, s, th)
    f = ca.vertcat(s * ca.cos(th), s * ca.sin(th), 0, 0)
    G = ca.SX([[0, 0], [0, 0], [1, 0], [0, 1]])
    return ControlAffineSystem(
        x=x,
        u=ca.vertcat(a, w),
        f=f,
        G=G,
        q=ca.vertcat(px, py, th),
        name=name,
        groups={"position": [0, 1], "speed": [2], "heading": [3]},
    )


def kinematic_unicycle(name: str = "kinematic_unicycle") -> ControlAffineSystem:
    """Kinematic unicycle: x = [p_x, p_y, θ], u = [v, ω]; ṗ = v (cos θ, sin θ), θ̇ = ω.

    Tasks of the position have relative degree 1 on this model. Groups: position, heading.
    """
    px, py, th = (ca.SX.sym(n) for n in ("px", "py", "theta"))
    v, w = ca.SX.sym("v"), ca.SX.sym("omega")
    x = ca.vertcat(px, py, th)
    f = ca.SX.zeros(3, 1)
    G = ca.vertcat(ca.horzcat(ca.cos(th), 0), ca.horzcat(ca.sin(th), 0), ca.horzcat(0, 1))
    return ControlAffineSystem(
        x=x, u=ca.vertcat(v, w), f=f, G=G, name=name, groups={"position": [0, 1], "heading": [2]}
    )


def _second_order(n, what: str, symbols: tuple[str, str, str], first: int, groups, name: str) -> ControlAffineSystem:
    """n coordinates driven by their accelerations: x = [q; q̇], u = q̈, f = [q̇; 0], G = [0; I], q = q.

    ``what`` names ``n`` in the error; ``symbols`` formats the names of q, q̇ and q̈ from the index
    (counted from ``first``); ``groups`` names the groups of q and of q̇.
    """
    if not isinstance(n, int) or n < 1:
        raise ModelError(f"{what}={n!r} must be a positive integer")
    q, dq, ddq = (ca.vertcat(*(ca.SX.sym(fmt.format(i + first)) for i in range(n))) for fmt in symbols)
    return ControlAffineSystem(
        x=ca.vertcat(q, dq),
        u=ddq,
        f=ca.vertcat(dq, ca.SX.zeros(n, 1)),
        G=ca.vertcat(ca.SX.zeros(n, n), ca.SX.eye(n)),
        q=q,
        name=name,
        groups={groups[0]: list(range(n)), groups[1]: list(range(n, 2 * n))},
    )


def double_integrator(name: str = "double_integrator", dim: int = 2) -> ControlAffineSystem:
    """Point mass in ``dim`` dimensions: x = [p; v], u = a; ṗ = v, v̇ = a. q = p."""
    return _second_order(dim, "dim", ("p{}", "v{}", "a{}"), 0, ("position", "velocity"), name)


def planar_arm(n_links: int = 3, lengths=None, name: str = "planar_arm") -> ControlAffineSystem:
    """Planar n-link arm with joint-acceleration inputs: x = [θ; θ̇], u = θ̈.

    ``lengths`` (m, default 1 each) are fixed link lengths used by the arm's task maps
    (:mod:`nspi_sym.tasks.arm`). q = θ. Groups: joints, joint_rates.
    """
    system = _second_order(n_links, "n_links", ("q{}", "dq{}", "ddq{}"), 1, ("joints", "joint_rates"), name)
    lengths = [1.0] * n_links if lengths is None else [float(v) for v in lengths]
    if len(lengths) != n_links or any(v <= 0 for v in lengths):
        raise ModelError(f"lengths={lengths!r} must be {n_links} positive numbers (m)")
    system.link_lengths = lengths
    return system

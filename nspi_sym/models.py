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


def double_integrator(name: str = "double_integrator", dim: int = 2) -> ControlAffineSystem:
    """Point mass in ``dim`` dimensions: x = [p; v], u = a; ṗ = v, v̇ = a. q = p."""
    if not isinstance(dim, int) or dim < 1:
        raise ModelError(f"dim={dim!r} must be a positive integer")
    p = ca.vertcat(*(ca.SX.sym(f"p{i}") for i in range(dim)))
    v = ca.vertcat(*(ca.SX.sym(f"v{i}") for i in range(dim)))
    a = ca.vertcat(*(ca.SX.sym(f"a{i}") for i in range(dim)))
    f = ca.vertcat(v, ca.SX.zeros(dim, 1))
    G = ca.vertcat(ca.SX.zeros(dim, dim), ca.SX.eye(dim))
    return ControlAffineSystem(
        x=ca.vertcat(p, v),
        u=a,
        f=f,
        G=G,
        q=p,
        name=name,
        groups={"position": list(range(dim)), "velocity": list(range(dim, 2 * dim))},
    )


def planar_arm(n_links: int = 3, lengths=None, name: str = "planar_arm") -> ControlAffineSystem:
    """Planar n-link arm with joint-acceleration inputs: x = [θ; θ̇], u = θ̈.

    ``lengths`` (m, default 1 each) are fixed link lengths used by the arm's task maps
    (:mod:`nspi_sym.tasks.arm`). q = θ. Groups: joints, joint_rates.
    """
    if not isinstance(n_links, int) or n_links < 1:
        raise ModelError(f"n_links={n_links!r} must be a positive integer")
    th = ca.vertcat(*(ca.SX.sym(f"q{i + 1}") for i in range(n_links)))
    dth = ca.vertcat(*(ca.SX.sym(f"dq{i + 1}") for i in range(n_links)))
    acc = ca.vertcat(*(ca.SX.sym(f"ddq{i + 1}") for i in range(n_links)))
    f = ca.vertcat(dth, ca.SX.zeros(n_links, 1))
    G = ca.vertcat(ca.SX.zeros(n_links, n_links), ca.SX.eye(n_links))
    system = ControlAffineSystem(
        x=ca.vertcat(th, dth),
        u=acc,
        f=f,
        G=G,
        q=th,
        name=name,
        groups={"joints": list(range(n_links)), "joint_rates": list(range(n_links, 2 * n_links))},
    )
    lengths = [1.0] * n_links if lengths is None else [float(v) for v in lengths]
    if len(lengths) != n_links or any(v <= 0 for v in lengths):
        raise ModelError(f"lengths={lengths!r} must be {n_links} positive numbers (m)")
    system.link_lengths = lengths
    return system

"""The linearised friction cone of a robot's contacts: rows r(λ) ≥ 0 on the contact forces, in newtons.

The ground is horizontal (normal: the world z axis), as for the metrics of
:class:`~nspi_sym.robots.contact.ContactDynamics`; μ is the friction coefficient.

**Point contact** (force f = (f_x, f_y, f_z), N, world axes): the pyramid of ``faces`` = n faces
inscribed in the cone ‖f_t‖ ≤ μ f_z, with face normals at the angles θ_k = 2πk/n and
μ' = μ cos(π/n) (the pyramid's edges lie on the cone):

    r_k = μ' f_z − (cos θ_k f_x + sin θ_k f_y),   k = 0 … n − 1,

each the force's distance (N) to the face along the tangent plane, scaled by nothing: r_k ≥ 0 for
every k ⇔ f is in the pyramid. Plus the normal row r_n = f_z (N).

**Flat contact** (wrench (f; m), N and N·m, world axes, the moment about the frame's origin o) on
a rectangular sole, ``(forward, back, half_width)`` (m) in the sole frame (x forward): the
*contact wrench cone*, the set of wrenches the sole's four corners can exert with each corner
force in its 4-face pyramid (μ' = μ cos(π/4)). In the sole frame, about the rectangle's centre
(half-lengths X = (forward + back)/2, Y = half_width), with f and τ the wrench there, it is
(Caron, Pham and Nakamura, "Stability of surface contacts for humanoid robots: closed-form
formulae of the contact wrench cone for rectangular support areas", ICRA 2015):

    |f_x| ≤ μ' f_z,   |f_y| ≤ μ' f_z,   |τ_x| ≤ Y f_z,   |τ_y| ≤ X f_z,
    −μ'(X + Y) f_z + |Y f_x − μ' τ_x| + |X f_y − μ' τ_y| ≤ τ_z
        ≤ μ'(X + Y) f_z − |Y f_x + μ' τ_x| − |X f_y + μ' τ_y|,

16 rows once the absolute values are expanded. Each row is divided by its f_z coefficient's
length scale (1, 1, Y, X, X + Y) so that every row is in newtons: r ≥ m means m newtons to
spare (a centre-of-pressure row: the CoP m/f_z·Y inside the edge). Plus the normal row r_n = f_z.
Why the wrench cone and not the corner forces: it is the same set (the corners' pyramids
summed), in rows of λ, the 6 numbers the dynamics give, so the filter's QP keeps its n_u
variables; with corner forces as variables (12 per sole) their split is not unique and the
QP's Hessian singular in them. The closed form exists for 4-face corner pyramids only, so
``faces`` applies to point contacts.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..checks import integer, positive
from ..errors import ConfigError

WRENCH_ROWS = 16


@dataclass(frozen=True)
class ConeRows:
    """The rows of one robot's linearised cones: ``friction`` (SX, the rows of every contact's
    pyramid or wrench cone, N), ``normal`` (SX, f_z per contact, N) and their names."""

    friction: ca.SX
    normal: ca.SX
    friction_names: list[str]
    normal_names: list[str]


def pyramid_rows(f: ca.SX, mu: float, faces: int) -> ca.SX:
    """The ``faces`` rows μ' f_z − (cos θ_k f_x + sin θ_k f_y) (N) of the inscribed pyramid (module docstring)."""
    mu_in = mu * np.cos(np.pi / faces)
    theta = 2.0 * np.pi * np.arange(faces) / faces
    return ca.vertcat(*(mu_in * f[2] - (np.cos(t) * f[0] + np.sin(t) * f[1]) for t in theta))


def wrench_cone_matrix(mu: float, X: float, Y: float) -> np.ndarray:
    """The 16 × 6 matrix U with U (f; τ) ≥ 0 the contact wrench cone (module docstring; f and τ in
    the sole frame about the rectangle's centre, each row scaled to newtons)."""
    m = mu * np.cos(np.pi / 4)
    rows = [
        [-1, 0, m, 0, 0, 0],
        [1, 0, m, 0, 0, 0],
        [0, -1, m, 0, 0, 0],
        [0, 1, m, 0, 0, 0],
        [0, 0, Y, -1, 0, 0],
        [0, 0, Y, 1, 0, 0],
        [0, 0, X, 0, -1, 0],
        [0, 0, X, 0, 1, 0],
    ]
    scale = [1, 1, 1, 1, Y, Y, X, X]
    for s1 in (1, -1):
        for s2 in (1, -1):
            # τ_z − τ_min ≥ 0: τ_z + μ'(X+Y) f_z − s1 (Y f_x − μ' τ_x) − s2 (X f_y − μ' τ_y) ≥ 0
            rows.append([-s1 * Y, -s2 * X, m * (X + Y), s1 * m, s2 * m, 1])
            # τ_max − τ_z ≥ 0: μ'(X+Y) f_z − s1 (Y f_x + μ' τ_x) − s2 (X f_y + μ' τ_y) − τ_z ≥ 0
            rows.append([-s1 * Y, -s2 * X, m * (X + Y), -s1 * m, -s2 * m, -1])
            scale += [X + Y, X + Y]
    return np.asarray(rows, dtype=float) / np.asarray(scale, dtype=float)[:, None]


def sole_rectangle(value, frame: str) -> tuple[float, float, float]:
    """``(forward, back, half_width)`` (m) of the sole of ``frame``, or a clear ConfigError."""
    try:
        fwd, back, half = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(
            f"soles[{frame!r}]={value!r} must be (forward, back, half_width) in m, the sole's rectangle in "
            f"its frame (x forward), e.g. (0.10, 0.10, 0.065)"
        ) from None
    if not (fwd + back > 0 and half > 0 and np.isfinite([fwd, back, half]).all()):
        raise ConfigError(f"soles[{frame!r}]=({fwd}, {back}, {half}): forward + back and half_width must be > 0 (m)")
    return fwd, back, half


def cone_rows(dyn, forces: ca.SX, mu: float, faces: int = 4, soles: dict | None = None) -> ConeRows:
    """The linearised cones (module docstring) of the contacts of ``dyn`` (a ContactDynamics) on
    ``forces`` (SX, its λ rows; any expression of the state and input): one pyramid of ``faces``
    faces per point contact, one wrench cone per flat contact with the rectangle ``soles[frame]``
    (``(forward, back, half_width)``, m)."""
    mu = positive(mu, "mu", hint=" (the friction coefficient)")
    faces = integer(faces, "faces", minimum=3, hint=" (the faces of each point contact's pyramid)")
    soles = dict(soles or {})
    robot = dyn.robot
    flat = [c.frame for c in dyn.contacts if c.kind == "flat"]
    missing, unknown = [f for f in flat if f not in soles], sorted(set(soles) - set(flat))
    if missing or unknown:
        raise ConfigError(
            f"soles: flat contacts {flat} need their rectangles, soles={{frame: (forward, back, half_width)}} (m); "
            f"missing {missing}, not a flat contact {unknown}"
        )
    friction, normal, names, normal_names, start = [], [], [], [], 0
    for c in dyn.contacts:
        f = forces[start : start + 3]
        if c.kind == "point":
            friction.append(pyramid_rows(f, mu, faces))
            names += [f"{c.frame}.face{k}" for k in range(faces)]
        else:
            fwd, back, half = sole_rectangle(soles[c.frame], c.frame)
            R = robot.frame_rotation(c.frame)
            offset = ca.mtimes(R, ca.DM([(fwd - back) / 2, 0.0, 0.0]))  # o → the rectangle's centre, world
            moment = forces[start + 3 : start + 6] - ca.cross(offset, f)  # about the centre
            wrench = ca.vertcat(ca.mtimes(R.T, f), ca.mtimes(R.T, moment))  # sole axes
            friction.append(ca.mtimes(ca.DM(wrench_cone_matrix(mu, (fwd + back) / 2, half)), wrench))
            names += [f"{c.frame}.wrench{k}" for k in range(WRENCH_ROWS)]
        normal.append(f[2])
        normal_names.append(f"{c.frame}.normal")
        start += c.rows
    return ConeRows(ca.vertcat(*friction), ca.vertcat(*normal), names, normal_names)

"""Distance between a robot's collision spheres and an obstacle: a set-based task (one row per sphere).

Each link is covered by spheres (centre c_i in the link frame, radius r_i): fitted to its URDF
collision geometry (:mod:`nspi_sym.robots.spheres`) or given. With the sphere's world centre
x_i(q) = p_link + R_link c_i, row i is the clearance

    σ_i = d(x_i) − r_i (m),

d the signed distance from a point to the obstacle (negative inside):

* ``"sphere"`` (centre c, radius ρ): d = ‖x − c‖ − ρ;
* ``"box"`` (centre c, half-extents e, axis-aligned): with z = |x − c| − e,
  d = ‖max(z, 0)‖ + min(max_k z_k, 0);
* ``"plane"`` (unit normal n, offset o; the obstacle is n·x < o): d = n·x − o.

As the paper's obstacle task: desired value ``safe_distance``, row i active while
σ_i < ``threshold`` and (when the joint velocities are states) the sphere approaches the
obstacle, σ̇_i < 0. ``clearance`` = σ (negative when a sphere is inside the obstacle).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from nspi_sym.errors import ModelError
from nspi_sym.params import ParameterSet, parameter
from nspi_sym.task import Task

from ._robot import approach_test, moves, robot_activation, robot_of

OBSTACLES = ("sphere", "box", "plane")


def _spheres(robot, links, spheres) -> list[tuple[str, np.ndarray, float]]:
    given = dict(spheres or {})
    for link in given:
        robot.frame_position(link)  # unknown link: a clear error
    if links is None:
        links = [k for k in robot.links if (robot.description.links[k].collisions or k in given) and moves(robot, k)]
    elif isinstance(links, str):
        links = [links]
    out = []
    for link in links:
        robot.frame_position(link)  # unknown link: a clear error
        if not moves(robot, link):
            raise ModelError(f"collision_distance: link {link!r} is fixed to the base (no joint moves it)")
        if link in given:
            try:
                items = [(np.asarray(c, dtype=float).reshape(3), float(r)) for c, r in given[link]]
            except (TypeError, ValueError):
                raise ModelError(
                    f"collision_distance: spheres[{link!r}] = {given[link]!r} must be [((x, y, z), radius), ...] (m)"
                ) from None
            for c, _ in items:
                if not np.all(np.isfinite(c)):
                    raise ModelError(
                        f"collision_distance: spheres[{link!r}] has a centre {c.tolist()}; centres must be finite (m)"
                    )
        else:
            items = robot.collision_spheres(link)
            if not items:
                raise ModelError(f"collision_distance: link {link!r} has no collision geometry; give its spheres")
        for c, r in items:
            if not (r > 0 and np.isfinite(r)):
                raise ModelError(
                    f"collision_distance: a sphere of link {link!r} has radius {r}; radii must be finite and > 0 m"
                )
            out.append((link, c, r))
    if not out:
        raise ModelError("collision_distance: no spheres (no link has collision geometry); pass links= and spheres=")
    return out


def _signed_distance(kind: str, x: ca.SX, pars: dict) -> ca.SX:
    if kind == "sphere":
        return ca.norm_2(x - pars["centre"].symbol) - pars["radius"].symbol
    if kind == "box":
        z = ca.fabs(x - pars["centre"].symbol) - pars["half_extents"].symbol
        out2 = ca.sumsqr(ca.fmax(z, 0))
        outside = ca.if_else(out2 > 0, ca.sqrt(ca.if_else(out2 > 0, out2, 1)), 0)
        return outside + ca.fmin(ca.mmax(z), 0)
    n = pars["normal"].symbol
    return ca.dot(n, x) / ca.norm_2(n) - pars["offset"].symbol


def collision_distance(
    system,
    links=None,
    spheres=None,
    obstacle: str = "sphere",
    centre=(0.5, 0.0, 0.5),
    radius: float = 0.1,
    half_extents=(0.1, 0.1, 0.1),
    normal=(0.0, 0.0, 1.0),
    offset: float = 0.0,
    safe_distance: float = 0.05,
    threshold: float = 0.1,
    activation: str = "hard",
    sharpness: float = 100.0,
    approach: str | None = "velocity",
    name: str = "collision",
) -> Task:
    """σ_i = clearance (m) between collision sphere i of ``links`` and the obstacle (module docstring).

    ``links``: link names (default: every link that moves and has collision geometry or given spheres;
    spheres whose centres no joint moves, e.g. on the axis of the first joint, are left out);
    ``spheres``: ``{link: [((x, y, z), radius), ...]}`` in the link frame (m), needed for links
    whose geometry is a mesh. ``obstacle``: "sphere" (``centre``, ``radius``), "box" (``centre``,
    ``half_extents``) or "plane" (``normal``, ``offset``). ``activation``: "hard", "smooth"
    (``sharpness`` in 1/m) or "always"; ``approach``: "velocity" (default) also requires
    σ̇_i < 0 (ignored at the velocity level, whose state has no velocity), None does not. Parameters: ``{name}.<obstacle field>``,
    ``{name}.safe_distance``, ``{name}.threshold``.
    """
    robot = robot_of(system)
    approach = approach_test(approach, "collision_distance")
    if obstacle not in OBSTACLES:
        raise ModelError(f"collision_distance: obstacle={obstacle!r} must be one of {OBSTACLES}")
    if not (safe_distance > 0 and threshold > 0):
        raise ModelError(f"collision_distance: safe_distance={safe_distance}, threshold={threshold} must be > 0 m")
    fields = {
        "sphere": {"centre": centre, "radius": radius},
        "box": {"centre": centre, "half_extents": half_extents},
        "plane": {"normal": normal, "offset": offset},
    }[obstacle]
    sizes = {"centre": 3, "radius": 1, "half_extents": 3, "normal": 3, "offset": 1}
    pars = {}
    for field, value in fields.items():
        pars[field] = parameter(f"{name}.{field}", value)
        if pars[field].size != sizes[field]:
            raise ModelError(f"collision_distance: {field}={value!r} needs {sizes[field]} number(s)")
    if obstacle == "sphere" and not radius > 0:
        raise ModelError(f"collision_distance: radius={radius} must be > 0 m")
    if obstacle == "box" and not np.all(np.asarray(half_extents, dtype=float) > 0):
        raise ModelError(f"collision_distance: half_extents={half_extents!r} must be > 0 m")
    if obstacle == "plane" and not np.linalg.norm(np.asarray(normal, dtype=float)) > 0:
        raise ModelError(f"collision_distance: normal={normal!r} must be a non-zero vector")
    d_safe = parameter(f"{name}.safe_distance", safe_distance)
    d_on = parameter(f"{name}.threshold", threshold)
    rows = []
    for link, c, r in _spheres(robot, links, spheres):
        x = robot.frame_position(link) + ca.mtimes(robot.frame_rotation(link), ca.SX(c.reshape(3, 1)))
        if ca.jacobian(x, robot.q).nnz() == 0:  # centre on the axis of every joint before it: never moves
            continue
        rows.append(_signed_distance(obstacle, x, pars) - r)
    if not rows:
        raise ModelError(f"collision_distance: no sphere of links {links!r} moves with the joints")
    h = ca.vertcat(*rows)
    act = robot_activation(system, activation, h, d_on.symbol, approach, sharpness)
    return Task(
        name=name,
        h=h,
        target=d_safe.symbol,
        params=ParameterSet([*pars.values(), d_safe, d_on]),
        activation=act,
        clearance=h,
        smooth=activation == "smooth",
    )

"""Figures and animations of robot scenarios in 3-D (PNG and GIF, headless).

A scenario is drawn in 3-D when its ``Setup.chain`` returns 3 × P points (frame origins of a
robot, base first, end effector last). Given the scenario's
:class:`~nspi_sym.campaigns.scenario.Setup` and the stored trial arrays grouped by controller:

* :func:`paths`: the end-effector paths of every trial in 3-D with the boxes of
  ``Setup.boxes`` (obstacles), the target (``Setup.goal``), and the arm's first and last poses
  of the first trial, one panel per controller;
* :func:`joint_positions`: each joint's position over time, every trial, against the joint's
  limits (``Setup.joint_limits``);
* :func:`animate_trial`: a GIF of one trial, the arm drawn as the polyline through its frames.

Matplotlib through :class:`matplotlib.figure.Figure` and the Agg canvas only (never pyplot).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from PIL import Image

from ..errors import ConfigError
from .figures import COLORS, new_figure, save_png
from .gif import write_gif


def is_3d(setup) -> bool:
    """Whether ``setup`` is drawn in 3-D: its chain gives 3 × P points."""
    fn = getattr(setup, "chain", None)
    return fn is not None and fn.size1_out(0) == 3


def tip_label(setup) -> str:
    """What the chain's last point is, for legends: the goal task's name ("end effector",
    "swing foot", "hand"), whose error decides success."""
    return str(getattr(setup, "goal_level", "") or "last point").replace("_", " ")


def chain_points(setup, X: np.ndarray) -> np.ndarray:
    """(N, P, 3) points of ``Setup.chain`` (m) at the N states of ``X``."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    n = X.shape[0]
    out = np.asarray(setup.chain.map(n)(X.T))  # 3 × (n·P), blocks of P columns per state
    return out.reshape(3, n, -1).transpose(1, 2, 0)


def box_faces(centre, half_extents) -> list[np.ndarray]:
    """The 6 faces (4 × 3 corners each, m) of the axis-aligned box at ``centre`` with ``half_extents``."""
    c, e = np.asarray(centre, dtype=float), np.asarray(half_extents, dtype=float)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    corners = c + signs * e
    faces = []
    for axis in range(3):
        for side in (-1, 1):
            idx = [i for i in range(8) if signs[i, axis] == side]
            quad = corners[idx]
            # order the four corners around the face
            others = [a for a in range(3) if a != axis]
            ang = np.arctan2(quad[:, others[1]] - c[others[1]], quad[:, others[0]] - c[others[0]])
            faces.append(quad[np.argsort(ang)])
    return faces


def _draw_scene(ax, setup) -> None:
    for k, (centre, half) in enumerate(getattr(setup, "boxes", [])):
        ax.add_collection3d(
            Poly3DCollection(box_faces(centre, half), facecolor="0.6", edgecolor="0.25", alpha=0.35, linewidths=0.6)
        )
        ax.plot([], [], [], "s", color="0.6", label="obstacle" if k == 0 else None)
    if setup.goal is not None:
        g = np.asarray(setup.goal, dtype=float)
        ax.plot([g[0]], [g[1]], [g[2]], "*", ms=14, color="gold", markeredgecolor="k", label="target", zorder=5)


def scene_bounds(setup, points: np.ndarray, pad: float = 0.05) -> np.ndarray:
    """(3, 2) cube bounds (m) covering ``points`` (K × 3), the boxes and the target, equal sides."""
    parts = [np.asarray(points, dtype=float).reshape(-1, 3)]
    for centre, half in getattr(setup, "boxes", []):
        parts.append(np.asarray(centre) + np.array([[-1.0], [1.0]]) * np.asarray(half))
    if setup.goal is not None:
        parts.append(np.asarray(setup.goal, dtype=float).reshape(1, 3))
    allp = np.concatenate(parts)
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    mid, half = (lo + hi) / 2, (hi - lo).max() / 2 + pad
    return np.stack([mid - half, mid + half], axis=1)


def _axes3d(ax, bounds: np.ndarray) -> None:
    ax.set_xlim(*bounds[0])
    ax.set_ylim(*bounds[1])
    ax.set_zlim(*bounds[2])
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.set_zlabel("z (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.view_init(elev=22, azim=-60)


def paths(setup, trials: dict[str, list[dict]], path, title: str = "") -> Path:
    """End-effector paths of every trial in 3-D, one panel per controller (module docstring)."""
    names = list(trials)
    chains = {name: [chain_points(setup, a["x"]) for a in trials[name]] for name in names}
    every = np.concatenate([c.reshape(-1, 3) for cs in chains.values() for c in cs]) if names else np.zeros((0, 3))
    bounds = scene_bounds(setup, every)
    fig = new_figure(4.8 * len(names) + 0.4, 5.0)
    for i, name in enumerate(names):
        ax = fig.add_subplot(1, len(names), i + 1, projection="3d")
        _draw_scene(ax, setup)
        c = COLORS.get(name, "tab:gray")
        for t_i, chain in enumerate(chains[name]):
            ee = chain[:, -1, :]
            ax.plot(
                ee[:, 0], ee[:, 1], ee[:, 2], color=c, alpha=0.5, lw=1.0, label=tip_label(setup) if t_i == 0 else None
            )
        if chains[name]:
            first = chains[name][0]
            ax.plot(*first[0].T, "-o", color="0.35", lw=2.0, ms=3, label="first pose")
            ax.plot(*first[-1].T, "-o", color=c, lw=2.0, ms=3, label="last pose (trial 0)")
        _axes3d(ax, bounds)
        n = len(trials[name])
        ax.set_title(f"{name}: {n} trial{'s' if n != 1 else ''}", fontsize=9)
        if i == 0:
            ax.legend(fontsize=7, loc="upper left")
    if title:
        fig.suptitle(title)
    return save_png(fig, path)


def joint_positions(setup, trials: dict[str, list[dict]], path, title: str = "") -> Path:
    """Every joint's position over time (all trials, per controller) against its limits."""
    lower, upper, names = setup.joint_limits
    n = len(names)
    cols = 2
    rows = (n + cols - 1) // cols
    fig = new_figure(8.0, 1.2 + 1.7 * rows)
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True).ravel()
    for j in range(n):
        ax = axes[j]
        for name, arrays in trials.items():
            for t_i, a in enumerate(arrays):
                ax.plot(
                    a["t"], a["x"][:, j], color=COLORS.get(name, "tab:gray"), lw=0.9, alpha=0.5,
                    label=name if t_i == 0 else None,
                )  # fmt: skip
        for lim in (lower[j], upper[j]):
            if np.isfinite(lim):
                ax.axhline(lim, color="k", ls="--", lw=1)
        ax.set_title(f"{names[j]} (limits dashed)", fontsize=8)
        ax.set_ylabel("rad", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7)
    for ax in axes[max(0, n - cols) : n]:
        ax.set_xlabel("time (s)", fontsize=8)
    if title:
        fig.suptitle(title)
    return save_png(fig, path)


def figure_set(setup, trials: dict[str, list[dict]], directory, scenario: str = "") -> list[tuple[str, Path, str]]:
    """The 3-D path figure and (with ``Setup.joint_limits``) the joint-position figure."""
    directory = Path(directory)
    out = [
        (
            "paths",
            paths(setup, trials, directory / "paths.png", title=scenario),
            "End-effector paths of all trials in 3-D with the obstacle and the target; the arm's first and last "
            "poses (trial 0).",
        )
    ]
    if getattr(setup, "joint_limits", None) is not None:
        out.append(
            (
                "joint_positions",
                joint_positions(setup, trials, directory / "joint_positions.png"),
                "Joint positions of every trial over time against the joint limits (dashed).",
            )
        )
    return out


def animate_trial(setup, arrays: dict, path, title: str = "", fps: int = 20, max_frames: int = 150) -> Path:
    """GIF of one trial (as stored by a campaign): the arm through its frames, its end-effector trail."""
    if fps < 1 or max_frames < 2:
        raise ConfigError(f"fps={fps} must be >= 1 and max_frames={max_frames} >= 2")
    X, t = np.asarray(arrays["x"]), np.asarray(arrays["t"])
    n = len(t)
    dt = float(t[1] - t[0]) if n > 1 else 1.0
    frames = list(range(0, n, max(1, int(round(1.0 / (fps * dt))))))
    if len(frames) > max_frames:
        frames = [int(round(v)) for v in np.linspace(0, n - 1, max_frames)]
    if frames[-1] != n - 1:
        frames.append(n - 1)
    chain = chain_points(setup, X)
    fig = new_figure(5.6, 5.2, layout=None)
    ax = fig.add_subplot(projection="3d")
    _draw_scene(ax, setup)
    _axes3d(ax, scene_bounds(setup, chain.reshape(-1, 3)))
    (trail,) = ax.plot([], [], [], color="tab:blue", lw=1.2, alpha=0.7, label=f"{tip_label(setup)} path")
    (arm,) = ax.plot([], [], [], "-o", color="tab:blue", lw=3, ms=4, label="arm")
    ax.legend(loc="upper left", fontsize=7)
    stamp = ax.set_title("", fontsize=9)

    def render(k) -> Image.Image:
        trail.set_data_3d(chain[: k + 1, -1, 0], chain[: k + 1, -1, 1], chain[: k + 1, -1, 2])
        arm.set_data_3d(chain[k, :, 0], chain[k, :, 1], chain[k, :, 2])
        stamp.set_text(f"{title}  t = {t[k]:.2f} s")
        fig.canvas.draw()
        return Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())

    return write_gif(render, frames, path, fps)

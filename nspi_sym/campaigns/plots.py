"""Figures of runs and comparisons (PNG, headless).

Every function takes the scenario's :class:`~nspi_sym.campaigns.scenario.Setup` (for the geometry:
obstacles, goal, which states are the agents' positions) and the stored trial arrays grouped
by controller, ``{controller: [arrays of trial 0, trial 1, ...]}``, and writes one PNG. The
figures reproduce the paper's (Section V):

* :func:`paths`: the paths of all trials with the obstacle(s), start and goal (one panel per
  controller); for several agents also their centroid; for an arm (``Setup.chain``) the
  end-effector paths and the arm's first and last poses.
* :func:`goal_distance`: mean distance to the goal over time with a ±1 std band per controller.
* :func:`agent_distance`: distance between agents over time (multi-agent scenarios).
* :func:`activation`: the fraction of trials in which each set-based task is active over time.
* :func:`task_errors`: every level's task error over time, mean ± 1 std per controller.

Robots (a ``Setup.chain`` of 3-D points) are drawn in 3-D by :mod:`.robot_plots` (paths, joint
positions against their limits).

Matplotlib is used through :class:`matplotlib.figure.Figure` and the Agg canvas only, never
pyplot, so nothing depends on (or changes) a display or the global backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.patches import Circle

from . import robot_plots
from .figures import COLORS, new_figure, save_png

AGENT_COLORS = [
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "tab:gray",
]


def color(controller: str, i: int = 0) -> str:
    return COLORS.get(controller, AGENT_COLORS[i % len(AGENT_COLORS)])


_figure = new_figure  # the name campaigns.animate calls


def chain_points(setup, X: np.ndarray) -> np.ndarray | None:
    """(N, P, 2) planar points of ``Setup.chain`` at the N states of ``X`` (None if no chain)."""
    fn = getattr(setup, "chain", None)
    if fn is None:
        return None
    X = np.atleast_2d(np.asarray(X, dtype=float))
    n = X.shape[0]
    out = np.asarray(fn.map(n)(X.T))  # 2 × (n·P), blocks of P columns per state
    P = out.shape[1] // n
    return out.reshape(2, n, P).transpose(1, 2, 0)


def agent_xy(setup, X: np.ndarray) -> list[np.ndarray]:
    """Each agent's (N, 2) path from the states ``X`` (N, n_x)."""
    return [np.asarray(X)[:, idx] for idx in setup.agent_positions]


def _mean_std(series: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    n = min(len(s) for s in series)
    arr = np.stack([np.asarray(s)[:n] for s in series])
    return arr.mean(axis=0), arr.std(axis=0)


def scene_bounds(setup, states: list[np.ndarray], pad: float = 0.06, coverage: float = 98.0):
    """((x_min, x_max), (y_min, y_max)) covering the obstacles, the goal and the paths.

    The paths are covered between their (100 − coverage)/2 and (100 + coverage)/2
    percentiles, so a few runaway trials do not shrink everything else to a dot (they run
    off the axes instead).
    """
    paths = []
    for X in states:
        chain = chain_points(setup, X)
        paths.append(chain.reshape(-1, 2) if chain is not None else np.concatenate(agent_xy(setup, X)))
    scene = [P[:1] for P in paths]  # the start of every path
    for centre, radius in setup.obstacles:
        scene.append(np.array([[centre[0] - radius, centre[1] - radius], [centre[0] + radius, centre[1] + radius]]))
    if setup.goal is not None:
        scene.append(np.array([setup.goal], dtype=float))
    path_pts = np.concatenate(paths) if paths else np.zeros((0, 2))
    path_pts = path_pts[np.all(np.isfinite(path_pts), axis=1)]
    if len(path_pts):
        tail = (100.0 - coverage) / 2
        scene.append(np.percentile(path_pts, [tail, 100.0 - tail], axis=0))
    allp = np.concatenate(scene)
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    margin = pad * float(max(hi - lo)) + 1e-6
    return (lo[0] - margin, hi[0] + margin), (lo[1] - margin, hi[1] + margin)


def _draw_scene(ax, setup) -> None:
    for k, (centre, radius) in enumerate(setup.obstacles):
        ax.add_patch(
            Circle(
                centre,
                radius,
                facecolor="0.55",
                edgecolor="0.25",
                alpha=0.7,
                zorder=1,
                label="obstacle" if k == 0 else None,
            )
        )
    if setup.goal is not None:
        ax.plot(
            *setup.goal,
            marker="*",
            markersize=16,
            color="gold",
            markeredgecolor="k",
            zorder=5,
            linestyle="none",
            label="goal",
        )


def paths(setup, trials: dict[str, list[dict]], path, title: str = "") -> Path:
    """Paths of every trial, one panel per controller (see the module docstring)."""
    if robot_plots.is_3d(setup):
        return robot_plots.paths(setup, trials, path, title)
    names = list(trials)
    multi = len(setup.agent_positions) > 1
    (x0, x1), (y0, y1) = scene_bounds(setup, [a["x"] for arrays in trials.values() for a in arrays])
    panel_h = float(np.clip(4.6 * (y1 - y0) / max(x1 - x0, 1e-9), 2.2, 6.5))
    fig = new_figure(4.6 * len(names) + 1.6, panel_h + 0.9)
    axes = fig.subplots(1, len(names), squeeze=False, sharex=True, sharey=True)[0]
    for ax, name in zip(axes, names):
        _draw_scene(ax, setup)
        for t_i, arrays in enumerate(trials[name]):
            X = arrays["x"]
            chain = chain_points(setup, X)
            if chain is not None:
                ee = chain[:, -1, :]
                ax.plot(
                    ee[:, 0],
                    ee[:, 1],
                    color=color(name),
                    alpha=0.45,
                    lw=1.0,
                    label=robot_plots.tip_label(setup) if t_i == 0 else None,
                )
                if t_i == 0:
                    for pose, shade, lab in ((chain[0], "0.4", "first pose"), (chain[-1], color(name), "last pose")):
                        ax.plot(pose[:, 0], pose[:, 1], "-o", color=shade, lw=2.5, ms=4, label=lab, zorder=4)
                continue
            xy = agent_xy(setup, X)
            for a, p in enumerate(xy):
                ax.plot(
                    p[:, 0],
                    p[:, 1],
                    color=AGENT_COLORS[a % len(AGENT_COLORS)] if multi else color(name),
                    alpha=0.5,
                    lw=0.9,
                    label=(f"agent {a + 1}" if multi and a < 4 else ("path" if not multi else None))
                    if t_i == 0
                    else None,
                )
                if t_i == 0:
                    ax.plot(*p[0], marker="o", color="k", ms=4, zorder=4)
            if multi:
                c = np.mean(np.stack(xy), axis=0)
                ax.plot(c[:, 0], c[:, 1], color="k", lw=1.0, ls="--", alpha=0.7, label="centroid" if t_i == 0 else None)
        n = len(trials[name])
        ax.set_title(f"{name}: {n} trial{'s' if n != 1 else ''}")
        ax.set_xlabel("x (m)")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("y (m)")
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.0, 1.0) if len(names) == 1 else None, fontsize=7)
    if len(names) > 1:
        axes[0].get_legend().remove()
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside right upper", fontsize=7)
    if title:
        fig.suptitle(title)
    return save_png(fig, path)


def goal_distance(
    trials: dict[str, list[dict]], path, tolerance: float | None = None, goal_level: str = "goal", title: str = ""
) -> Path:
    """Mean goal-task error over time, ±1 std band, one line per controller."""
    fig = new_figure()
    ax = fig.subplots()
    for name, arrays in trials.items():
        if not arrays:
            continue
        gi = int(arrays[0]["goal_index"])
        t = arrays[0]["t"]
        mean, std = _mean_std([a["errors"][:, gi] for a in arrays])
        t = t[: len(mean)]
        ax.plot(t, mean, color=color(name), lw=2, label=f"{name} mean ({len(arrays)} trials)")
        ax.fill_between(t, mean - std, mean + std, color=color(name), alpha=0.2, label=f"{name} ±1 std")
    if tolerance is not None:
        ax.axhline(tolerance, color="k", ls=":", lw=1, label=f"tolerance {tolerance:g}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"distance to goal, task '{goal_level}' (m)")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "Distance to the goal over time")
    return save_png(fig, path)


def pair_distances(setup, X: np.ndarray) -> np.ndarray:
    """(N, n_pairs) distances between the agents of ``Setup.spacing_pairs`` (m)."""
    xy = agent_xy(setup, X)
    return np.stack([np.linalg.norm(xy[i] - xy[j], axis=1) for i, j in setup.spacing_pairs], axis=1)


def agent_distance(setup, trials: dict[str, list[dict]], path, desired: float | None = None, title: str = "") -> Path:
    """Distance between agents over time: mean ± 1 std over trials (of the mean over pairs),
    and the mean over trials of the closest pair (dotted) when there are several pairs."""
    fig = new_figure()
    ax = fig.subplots()
    n_pairs = len(setup.spacing_pairs)
    for name, arrays in trials.items():
        if not arrays:
            continue
        t = arrays[0]["t"]
        per = [pair_distances(setup, a["x"]) for a in arrays]
        mean, std = _mean_std([d.mean(axis=1) for d in per])
        t = t[: len(mean)]
        label = "distance" if n_pairs == 1 else "mean pair distance"
        ax.plot(t, mean, color=color(name), lw=2, label=f"{name} {label}")
        ax.fill_between(t, mean - std, mean + std, color=color(name), alpha=0.2)
        if n_pairs > 1:
            mn, _ = _mean_std([d.min(axis=1) for d in per])
            ax.plot(t, mn, color=color(name), lw=1, ls=":", label=f"{name} closest pair")
    if desired is not None:
        ax.axhline(desired, color="k", ls="--", lw=1, label=f"desired {desired:g} m")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("distance between agents (m)")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"Distance between agents ({n_pairs} pair{'s' if n_pairs != 1 else ''}), ±1 std over trials")
    return save_png(fig, path)


def activation(trials: dict[str, list[dict]], path, title: str = "") -> Path:
    """Fraction of trials in which each level is active, over time (one panel per controller).

    Levels that are active all the time (no activation condition) are left out.
    """
    names = list(trials)
    fig = new_figure(7.0, 2.2 + 1.6 * len(names))
    axes = fig.subplots(len(names), 1, squeeze=False, sharex=True)[:, 0]
    for ax, name in zip(axes, names):
        arrays = trials[name]
        levels = [str(s) for s in arrays[0]["level_names"]]
        t = arrays[0]["t"]
        A = np.stack([a["activation"] for a in arrays])  # trials × steps × levels
        shown = 0
        for k, lev in enumerate(levels):
            if np.all(A[:, :, k] >= 1.0):
                continue
            ax.plot(t, A[:, :, k].mean(axis=0), lw=1.4, label=f"level {k + 1}: {lev}")
            shown += 1
        if not shown:
            ax.text(0.5, 0.5, "every level always active", transform=ax.transAxes, ha="center", va="center")
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("active (fraction)")
        ax.set_title(f"{name}: activation over time ({len(arrays)} trials)", fontsize=9)
        ax.grid(True, alpha=0.3)
        if shown:
            ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    if title:
        fig.suptitle(title)
    return save_png(fig, path)


def task_errors(trials: dict[str, list[dict]], path, title: str = "") -> Path:
    """Each level's task error ‖σ_d − σ‖ over time, mean ± 1 std per controller."""
    first = next(iter(trials.values()))[0]
    levels = [str(s) for s in first["level_names"]]
    fig = new_figure(7.0, 1.2 + 2.0 * len(levels))
    axes = fig.subplots(len(levels), 1, squeeze=False, sharex=True)[:, 0]
    for k, (ax, lev) in enumerate(zip(axes, levels)):
        for name, arrays in trials.items():
            t = arrays[0]["t"]
            mean, std = _mean_std([a["errors"][:, k] for a in arrays])
            t = t[: len(mean)]
            ax.plot(t, mean, color=color(name), lw=1.6, label=name)
            ax.fill_between(t, mean - std, mean + std, color=color(name), alpha=0.2)
        ax.set_ylabel("‖σ_d − σ‖")
        ax.set_title(f"level {k + 1}: {lev}", fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time (s)")
    if title:
        fig.suptitle(title)
    return save_png(fig, path)


def figure_set(
    setup,
    trials: dict[str, list[dict]],
    directory,
    summaries: dict | None = None,
    desired_spacing: float | None = None,
    scenario: str = "",
) -> list[tuple[str, Path, str]]:
    """Write every figure that applies; returns ``(name, path, caption)`` tuples."""
    directory = Path(directory)
    first = next(iter(summaries.values())) if summaries else {}
    tol = first.get("tolerance")
    goal_level = first.get("goal_level") or "goal"
    if robot_plots.is_3d(setup):
        out = robot_plots.figure_set(setup, trials, directory, scenario)
        if getattr(setup, "figures", None) is not None:  # the scenario's own (e.g. a legged robot's)
            out += list(setup.figures(setup, trials, directory))
    else:
        figure = paths(setup, trials, directory / "paths.png", title=scenario)
        out = [("paths", figure, "Paths of all trials with the obstacle(s) and the goal.")]
    out += [
        (
            "goal_distance",
            goal_distance(trials, directory / "goal_distance.png", tol, goal_level),
            "Mean distance to the goal over time, ±1 standard deviation over trials, per controller.",
        ),
    ]
    if setup.spacing_pairs and len(setup.agent_positions) > 1:
        out.append(
            (
                "agent_distance",
                agent_distance(setup, trials, directory / "agent_distance.png", desired_spacing),
                "Distance between agents over time, ±1 standard deviation over trials.",
            )
        )
    out.append(
        (
            "activation",
            activation(trials, directory / "activation.png"),
            "Fraction of trials in which each set-based task is active, over time.",
        )
    )
    out.append(
        (
            "task_errors",
            task_errors(trials, directory / "task_errors.png"),
            "Task error of every level over time, mean ±1 standard deviation per controller.",
        )
    )
    return out

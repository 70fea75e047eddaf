"""The report figures of legged scenarios (``Setup.figures`` of :mod:`.legged`): a top view and the
contact forces over time.

* :func:`top_view`: the ground plane from above, one panel per controller: the stance feet's
  support polygon at the start, the CoM's ground path of every trial, the last chain point's path,
  the obstacles' footprints and the target.
* :func:`contact_force_figure`: each stance foot's normal force over time (the model's λ(x, u) and,
  on MuJoCo, the measured one) and the smallest friction-cone margin of the model's forces.

Matplotlib is imported when a figure is drawn, not when a scenario is built.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..checks import positive

# the names of the per-trial signals (``signal_<name>``, :func:`.legged.signals`) the figures draw
SIGNAL_FORCES, SIGNAL_COM, SIGNAL_FEET = "contact_forces", "com", "feet"


def _support(points: np.ndarray) -> np.ndarray:
    from ..robots.contact import convex_hull

    hull = convex_hull(points)
    return np.vstack([hull, hull[:1]])


def top_view(setup, trials: dict[str, list[dict]], feet: list[str], path, title: str = "") -> Path:
    """The ground plane from above, one panel per controller: the stance feet's support polygon at
    the start (first trial), the CoM's ground path of every trial (``signal_com``), the last chain
    point's path (the swing foot), the boxes' footprints and the target."""
    from matplotlib.patches import Rectangle

    from .figures import COLORS, new_figure, save_png
    from .robot_plots import chain_points

    names = list(trials)
    fig = new_figure(4.2 * max(len(names), 1) + 0.4, 4.4)
    axes = fig.subplots(1, max(len(names), 1), squeeze=False).ravel()
    for ax, name in zip(axes, names):
        arrays = trials[name]
        c = COLORS.get(name, "tab:gray")
        if arrays and f"signal_{SIGNAL_FEET}" in arrays[0]:
            pts = np.asarray(arrays[0][f"signal_{SIGNAL_FEET}"], dtype=float)[0].reshape(-1, 3)[:, :2]
            poly = _support(pts)
            ax.fill(poly[:, 0], poly[:, 1], color="0.85", zorder=0, label="support polygon (start)")
            ax.plot(pts[:, 0], pts[:, 1], "ks", ms=5, label="stance feet")
        for k, a in enumerate(arrays):
            if f"signal_{SIGNAL_COM}" in a:
                com = np.asarray(a[f"signal_{SIGNAL_COM}"], dtype=float)
                ax.plot(com[:, 0], com[:, 1], color=c, lw=1.0, alpha=0.6, label="CoM path" if k == 0 else None)
            if getattr(setup, "chain", None) is not None:
                tip = chain_points(setup, a["x"])[:, -1, :]
                ax.plot(
                    tip[:, 0], tip[:, 1], color=c, lw=0.8, ls="--", alpha=0.5, label="swing foot" if k == 0 else None
                )
        for k, (centre, half) in enumerate(getattr(setup, "boxes", [])):
            ax.add_patch(
                Rectangle(
                    (centre[0] - half[0], centre[1] - half[1]), 2 * half[0], 2 * half[1],
                    facecolor="tab:red", alpha=0.3, label="obstacle" if k == 0 else None,
                )
            )  # fmt: skip
        if setup.goal is not None:
            ax.plot([setup.goal[0]], [setup.goal[1]], "*", ms=12, color="gold", markeredgecolor="k", label="target")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
        ax.set_title(f"{name}: {len(arrays)} trial(s), from above", fontsize=9)
    if names:
        axes[0].legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title)
    return save_png(fig, path)


def contact_force_figure(
    trials: dict[str, list[dict]], feet: list[str], mu: float, path, title: str = "", plant_feet=None
) -> Path:
    """Each stance foot's normal force over time (the model's λ, solid; MuJoCo's measured force,
    dotted, when stored) and the friction-cone margin μ f_n − ‖f_t‖ of the model's forces (N), every
    trial, per controller. ``plant_feet``: the order of the feet in ``stats_plant.foot_forces``
    (default ``feet``)."""
    from .figures import COLORS, new_figure, save_png

    n = len(feet)
    plant_feet = list(feet if plant_feet is None else plant_feet)
    column = {f: plant_feet.index(f) for f in feet if f in plant_feet}
    fig = new_figure(8.0, 1.6 * (n + 1) + 0.8)
    axes = fig.subplots(n + 1, 1, squeeze=False, sharex=True).ravel()
    for name, arrays in trials.items():
        c = COLORS.get(name, "tab:gray")
        for k, a in enumerate(arrays):
            label = name if k == 0 else None
            t = np.asarray(a["t"], dtype=float)
            if f"signal_{SIGNAL_FORCES}" in a:
                lam = np.asarray(a[f"signal_{SIGNAL_FORCES}"], dtype=float)
                for j in range(n):
                    axes[j].plot(t[: len(lam)], lam[:, 3 * j + 2], color=c, lw=0.8, alpha=0.5, label=label)
            measured = a.get("stats_plant.foot_forces")
            if measured is not None and np.ndim(measured) == 2 and np.shape(measured)[1] == 3 * len(plant_feet):
                measured = np.asarray(measured, dtype=float)
                for j, foot in enumerate(feet):
                    if foot not in column:
                        continue
                    axes[j].plot(
                        t[1 : 1 + len(measured)], measured[:, 3 * column[foot] + 2], color=c, lw=0.8, ls=":", alpha=0.6,
                        label=f"{name} (MuJoCo)" if k == 0 else None,
                    )  # fmt: skip
            if "margin_friction_cone" in a:
                m = np.asarray(a["margin_friction_cone"], dtype=float)
                axes[n].plot(t[: len(m)], m.min(axis=1), color=c, lw=0.8, alpha=0.5, label=label)
    for j, foot in enumerate(feet):
        axes[j].set_ylabel("f_n (N)", fontsize=8)
        axes[j].set_title(f"{foot}: normal force (model solid, MuJoCo dotted)", fontsize=8)
    axes[n].axhline(0.0, color="k", ls="--", lw=1)
    axes[n].set_ylabel("N", fontsize=8)
    axes[n].set_title(f"smallest friction-cone margin μ f_n − ‖f_t‖ of the model's forces (μ = {mu:g})", fontsize=8)
    axes[n].set_xlabel("time (s)", fontsize=8)
    for ax in axes:
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title)
    return save_png(fig, path)


def figure_function(feet: list[str], mu: float, plant_feet=None):
    """``Setup.figures``: (setup, trials, directory) → the top view and the contact-force figure
    (``plant_feet``: the order of the floor plant's measured feet, default ``feet``)."""
    feet, mu = list(feet), positive(mu, "mu", hint=" (the floor's friction coefficient)")

    def figures(setup, trials, directory) -> list[tuple[str, Path, str]]:
        directory = Path(directory)
        return [
            (
                "top_view",
                top_view(setup, trials, feet, directory / "top_view.png"),
                "From above: the stance feet's support polygon at the start, the CoM's ground path and the swing "
                "foot's path (dashed) of every trial, the obstacle's footprint and the target.",
            ),
            (
                "contact_forces",
                contact_force_figure(trials, feet, mu, directory / "contact_forces.png", plant_feet=plant_feet),
                "Each stance foot's normal force over time (the model's λ(x, u) solid, MuJoCo's measured force "
                "dotted) and the smallest friction-cone margin of the model's forces (below 0: outside the cone).",
            ),
        ]

    return figures

"""Animated GIF of one stored trial: robots (with their heading), obstacle(s), goal and paths.

Rendered with Matplotlib (Agg canvas, no display; the static scene is drawn once and only
the moving artists per frame) and written as a GIF with Pillow. Long runs are subsampled to at most
``max_frames`` frames; the GIF plays in real time at ``fps`` frames per second unless that would
need more frames than allowed, in which case it plays faster (the title shows the time).

With plant options (``plant``, ``plant.*``) the trial is run again on that plant, with the
campaign's other values and the trial's seed, and the animation draws the plant's true state
(a MuJoCo run: MuJoCo's trajectory, not the design model's prediction).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from PIL import Image

from ..errors import ConfigError
from . import plots, robot_plots
from .gif import write_gif
from .record import FileList
from .spec import trial_seed
from .storage import TrialStore, load_campaign
from .trial import build_setup, is_failed, simulate_setup, trial_arrays


def _heading_indices(setup) -> list[int | None]:
    system = setup.hierarchy.system
    out = []
    for a in range(len(setup.agent_positions)):
        try:
            out.append(
                system.group_index("heading", system.agents[a].name)[0]
                if len(system.agents) > 1
                else system.group_index("heading")[0]
            )
        except Exception:  # a model without a heading state (e.g. a point mass)
            out.append(None)
    return out


def animate_trial(setup, arrays: dict, path, title: str = "", fps: int = 20, max_frames: int = 150) -> Path:
    """Write the GIF of one trial's ``arrays`` (as stored by a campaign) to ``path``."""
    if fps < 1 or max_frames < 2:
        raise ConfigError(f"fps={fps} must be >= 1 and max_frames={max_frames} >= 2")
    if robot_plots.is_3d(setup):
        return robot_plots.animate_trial(setup, arrays, path, title=title, fps=fps, max_frames=max_frames)
    X, t = np.asarray(arrays["x"]), np.asarray(arrays["t"])
    n = len(t)
    dt = float(t[1] - t[0]) if n > 1 else 1.0
    stride = max(1, int(round(1.0 / (fps * dt))))
    frames = list(range(0, n, stride))
    if len(frames) > max_frames:
        frames = [int(round(v)) for v in np.linspace(0, n - 1, max_frames)]
    if frames[-1] != n - 1:
        frames.append(n - 1)
    chain = plots.chain_points(setup, X)
    xy = plots.agent_xy(setup, X)
    headings = _heading_indices(setup)
    fig = plots._figure(6.4, 5.0)
    ax = fig.subplots()
    plots._draw_scene(ax, setup)
    xl, yl = plots.scene_bounds(setup, [X], pad=0.08)
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    arrow_len = 0.05 * max(xl[1] - xl[0], yl[1] - yl[0])
    artists = []
    if chain is not None:
        (trail,) = ax.plot([], [], color="tab:blue", lw=1.2, alpha=0.7, label=f"{robot_plots.tip_label(setup)} path")
        (arm,) = ax.plot([], [], "-o", color="tab:blue", lw=3, ms=5, label="arm")
        artists = [trail, arm]
    else:
        trails, bodies, noses = [], [], []
        for a in range(len(xy)):
            c = plots.AGENT_COLORS[a % len(plots.AGENT_COLORS)]
            trails.append(ax.plot([], [], color=c, lw=1.0, alpha=0.7)[0])
            bodies.append(ax.plot([], [], "o", color=c, ms=7, markeredgecolor="k")[0])
            noses.append(ax.plot([], [], color="k", lw=1.5)[0])
        centroid_line = (
            ax.plot([], [], color="k", ls="--", lw=1, alpha=0.6, label="centroid")[0] if len(xy) > 1 else None
        )
        artists = trails + bodies + noses + ([centroid_line] if centroid_line else [])
    stamp = ax.set_title("")
    ax.legend(loc="upper right", fontsize=7)

    def draw(k):
        if chain is not None:
            trail.set_data(chain[: k + 1, -1, 0], chain[: k + 1, -1, 1])
            arm.set_data(chain[k, :, 0], chain[k, :, 1])
        else:
            for a, p in enumerate(xy):
                trails[a].set_data(p[: k + 1, 0], p[: k + 1, 1])
                bodies[a].set_data([p[k, 0]], [p[k, 1]])
                hi = headings[a]
                if hi is not None:
                    th = X[k, hi]
                    noses[a].set_data(
                        [p[k, 0], p[k, 0] + arrow_len * np.cos(th)], [p[k, 1], p[k, 1] + arrow_len * np.sin(th)]
                    )
            if centroid_line is not None:
                c = np.mean(np.stack(xy), axis=0)
                centroid_line.set_data(c[: k + 1, 0], c[: k + 1, 1])
        stamp.set_text(f"{title}  t = {t[k]:.2f} s")
        return [*artists, stamp]

    # Draw the static scene once, then per frame restore it and draw only the moving artists
    # (Agg blitting): a full redraw per frame is ~20 times slower.
    moving = [*artists, stamp]
    for a in moving:
        a.set_animated(True)
    fig.canvas.draw()
    fig.set_layout_engine("none")
    background = fig.canvas.copy_from_bbox(fig.bbox)

    def render(k) -> Image.Image:
        fig.canvas.restore_region(background)
        for a in draw(k):
            fig.draw_artist(a)
        return Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())

    return write_gif(render, frames, path, fps)


LOOP_OPTIONS = ("plant", "controller.delay_compensation")  # besides plant.<name>


def plant_options(values: dict | None) -> dict:
    """``values`` checked to be options of the loop only (``plant``, ``plant.<name>``,
    ``controller.delay_compensation``), or a clear error."""
    values = dict(values or {})
    other = sorted(k for k in values if k not in LOOP_OPTIONS and not k.startswith("plant."))
    if other:
        raise ConfigError(
            f"nspi animate re-runs a stored trial on another plant and takes only plant options (--plant, --set "
            f"plant.NAME=VALUE, --set controller.delay_compensation=True), not {other}: they change the "
            f"controller's problem; run a campaign with them instead"
        )
    return values


def trial_on_plant(root, spec, trial: int, controller: str | None = None, plant: dict | None = None):
    """(setup, arrays, controller) of trial ``trial`` of ``controller`` (default: the campaign's
    first) in campaign ``root`` (its ``spec``): the stored arrays, or, with ``plant`` options, the
    trial run again on that plant (the campaign's other values, the trial's seed)."""
    plant = plant_options(plant)
    if controller is None:
        controller = spec.controllers[0]
    elif controller not in spec.controllers:
        raise ConfigError(f"{root} has no trials of controller {controller!r}; it holds {spec.controllers}")
    if isinstance(trial, bool) or not isinstance(trial, int) or not 0 <= trial < spec.trials:
        raise ConfigError(
            f"--trial {trial!r} must be an integer from 0 to {spec.trials - 1} (the campaign has {spec.trials})"
        )
    if not plant:
        arrays = TrialStore(root).load(spec, controller, trial)
        if is_failed(arrays):
            raise ConfigError(
                f"trial {trial} of {controller!r} diverged ({arrays['error']}); it has no trajectory to animate"
            )
        return build_setup(spec.scenario, "pd", spec.overrides), arrays, controller
    setup = build_setup(spec.scenario, controller, {**spec.overrides, **plant})
    try:
        result = simulate_setup(setup, controller, trial_seed(spec.seed, trial))
    except FloatingPointError as exc:
        raise ConfigError(
            f"trial {trial} of {controller!r} diverged on the plant {plant} ({exc}); it has no trajectory to animate"
        ) from None
    return setup, trial_arrays(setup, result), controller


def plant_tag(plant: dict) -> str:
    """A file-name tag of plant options: ``{"plant": "mujoco", "plant.delay": 1}`` -> ``mujoco_delay=1``."""
    parts = [str(v) if k == "plant" else f"{k.split('.', 1)[-1]}={v}" for k, v in sorted(plant.items())]
    return re.sub(r"[^A-Za-z0-9._=+-]", "-", "_".join(parts))


def animate_campaign(
    root, trial: int, controller: str | None = None, out=None, fps: int = 20, max_frames: int = 150, plant=None
) -> Path:
    """GIF of trial ``trial`` of ``controller`` (default: the campaign's first) in campaign ``root``;
    with ``plant`` options the trial is run again on that plant (:func:`trial_on_plant`)."""
    root, plant = Path(root), plant_options(plant)
    spec, _ = load_campaign(root)
    setup, arrays, controller = trial_on_plant(root, spec, trial, controller, plant)
    name, title = f"{controller}-trial-{trial:05d}", f"{spec.scenario}, {controller}, trial {trial}"
    if plant:
        name, title = f"{name}-{plant_tag(plant)}", f"{title}, {plant_tag(plant)}"
    path = Path(out) if out else root / "animations" / f"{name}.gif"
    if not out:
        FileList(root).add(path)  # the campaign's own file: --force may delete it
    return animate_trial(setup, arrays, path, title=title, fps=fps, max_frames=max_frames)

"""``nspi animate DIR --trial K [--controller C] [--out FILE] [--plant NAME] [--set plant.NAME=VALUE]``.

A GIF of one stored trial; with ``--plant`` or ``--set plant.*`` the trial is run again on that
plant (the campaign's other values, the trial's seed) and the GIF draws the plant's trajectory.
"""

from __future__ import annotations

from ._common import add_plant_option, add_set_option, overrides


def register(sub) -> None:
    p = sub.add_parser("animate", help="write a GIF of one trial of a run or compare directory")
    p.add_argument("dir", help="the --out directory of nspi run or nspi compare")
    p.add_argument("--trial", type=int, default=0, help="trial index K (default 0)")
    p.add_argument("--controller", default=None, help="which controller's trial (default: the first of the campaign)")
    p.add_argument("--out", default=None, metavar="FILE", help="GIF path (default DIR/animations/C-trial-K.gif)")
    p.add_argument("--fps", type=int, default=20, help="frames per second")
    p.add_argument("--max-frames", type=int, default=150, help="at most this many frames (the run is subsampled)")
    add_plant_option(p)
    add_set_option(p)
    p.set_defaults(func=main)


def main(args) -> int:
    from nspi_sym.campaigns.animate import animate_campaign

    path = animate_campaign(
        args.dir, args.trial, args.controller, args.out, fps=args.fps, max_frames=args.max_frames, plant=overrides(args)
    )
    print(path)
    return 0

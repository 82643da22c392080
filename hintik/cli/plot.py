"""``hintik plot``: draw a saved run (``hintik run --out r.npz``) without running it again."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_parser"]


def _cmd_plot(a: argparse.Namespace) -> int:
    # imported here: the figure code loads matplotlib or plotly, which only this command needs
    import numpy as np

    from hintik.errors import OutputError
    from hintik.plot import check_image_type, plot_episode
    from hintik.plot3d import html_available, plot_episode_3d, write_html
    from hintik.sim.result import Episode
    from hintik.sim.spaces.tube import Space

    out = Path(a.out)
    html = out.suffix.lower() in (".html", ".htm")
    if html:
        html_available()
    else:
        check_image_type(out)
    if out.is_dir() or not out.parent.is_dir():
        why = "is a folder" if out.is_dir() else "its folder does not exist"
        raise OutputError(f"{out}: {why}")
    ep = Episode.load(a.result)
    space = Space.load(a.space)
    if html:
        write_html(ep, space, out)
    elif space.planar and bool(np.all(ep.joints[..., 2] == 0.0)):
        plot_episode(ep, space, out)  # a planar arm in a planar space: the paper's figure
    else:
        plot_episode_3d(ep, space, out)
    print(f"wrote {out}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``plot`` to the ``hintik`` subcommands."""
    r = sub.add_parser(
        "plot",
        help="draw a saved run (hintik run --out) as a figure or an interactive page",
        description="Draw the run saved in RESULT (an .npz from hintik run --out or "
        "Episode.to_npz) in SPACE, without running it again. OUT's suffix chooses: .html "
        "an interactive 3-D page (plotly), else an image (PNG, PDF, SVG): the planar "
        "figure for a planar arm in a planar space, the 3-D figure otherwise.",
    )
    r.add_argument("result", help="the saved run, an .npz file")
    r.add_argument("space", help="the space it ran in: a bundled name (hintik list) or a "
                   "JSON file, as hintik run takes it")
    r.add_argument("out", help="the figure to write (.png, .pdf, .svg) or page (.html)")
    r.set_defaults(func=_cmd_plot)

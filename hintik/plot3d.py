"""3-D figures of an episode: a static figure (matplotlib's mplot3d) and a
self-contained interactive page (plotly), both imported lazily.

:func:`plot_episode_3d` draws the space in 3-D (a round pipe as a translucent tube
around its centerline with the bulkhead at its mouth, a triangle mesh as its
translucent triangles, a planar space's walls as vertical strips about z = 0), the
arm's snapshots (frame origins joined) coloured by control step with a colour bar, the
planned path and the target trail, on equal axis scales, beside the joint profiles of
the planar figure (:func:`hintik.plot.profiles_panel`). :func:`write_html` writes the
same scene as one HTML file with plotly.js inlined (no server, no network): the arm at
every step behind a time slider and a play button.

The space is read through the space protocol
(:class:`hintik.sim.spaces.protocol.SpaceLike`), never by its kind: what to draw is its
``surfaces()`` (:class:`hintik.sim.spaces.drawing.Surfaces`: a round wall, a bulkhead, a
dotted centre line, triangles, planar wall strips; each drawn where present), the
contact marker its ``contact_point(joints)``, the view's bend plane its
``guide_line()`` (none for a ``planar`` space).

The arm is always drawn over the space (the tube is see-through), so a snapshot
inside the pipe stays visible from any view.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hintik.errors import HintikError, OutputError, SpaceError
from hintik.plot import (
    _CMAP,
    _TITLE_PT,
    _fill,
    _plt,
    _save,
    check_image_type,
    episode_title,
    first_contact,
    profiles_panel,
)
from hintik.sim.spaces.drawing import Surfaces, bulkhead_surface, tube_surface, wall_quads
from hintik.sim.spaces.protocol import SpaceLike

if TYPE_CHECKING:
    from hintik.sim.result import Episode

__all__ = [
    "html_available",
    "plot_episode_3d",
    "draw_episode_3d",
    "figure_3d",
    "write_html",
    "episode_figure_html",
    "tube_surface",
    "bulkhead_surface",
    "wall_quads",
    "snapshot_steps",
    "contact_point_3d",
    "bend_normal",
    "projection_axes",
    "draw_projection",
    "ARM_HTML",
]

#: the arm's colour on the interactive page (the static figure colours it by step)
ARM_HTML = "#1f3fbf"
_PATH = "#d62728"
_TARGET = "#ff7f0e"
_WALL = "#8c8c8c"
_CONTACT = "#ff00ff"



def snapshot_steps(T: int, every: int | None = None) -> list[int]:
    """The steps drawn of a run of ``T`` states: every ``every``-th (default about 25
    snapshots) and the last."""
    every = every or max(1, T // 25)
    return sorted(set(range(0, T, every)) | {T - 1})


#: what the figures use of the space protocol
_DRAWN = ("kind", "planar", "surfaces", "contact_point", "guide_line")


def _space(space: Any) -> SpaceLike:
    """``space``, refused in one line unless it has the space protocol's drawing hooks
    (:data:`_DRAWN`; a space without a centerline has no ``mouth``, which no figure
    needs)."""
    missing = [a for a in _DRAWN if not hasattr(space, a)]
    if missing:
        raise SpaceError(f"{getattr(space, 'name', 'space')}: 3-D figures draw spaces of the "
                         f"space protocol; kind {getattr(space, 'kind', None)!r} has no "
                         f"{', '.join(missing)}")
    return space  # type: ignore[no-any-return]


def contact_point_3d(ep: Episode, space: Any, step: int) -> np.ndarray | None:
    """``(3,)`` [m] the point of the arm at ``step`` nearest the solid, or None where the
    space does not tell it: the space's ``contact_point`` of the arm's frame origins."""
    return _space(space).contact_point(np.asarray(ep.joints[step], dtype=float))


def _space_points(space: Any) -> np.ndarray:
    """``(N, 3)`` points that bound the drawn space (:meth:`Surfaces.points`)."""
    return _space(space).surfaces().points()


def _drawn_points(ep: Episode, space: Any) -> np.ndarray:
    """``(N, 3)`` [m] every finite point drawn: arm, path, target trail, space."""
    pts = np.concatenate([np.asarray(ep.joints, dtype=float).reshape(-1, 3),
                          np.asarray(ep.path, dtype=float).reshape(-1, 3),
                          np.asarray(ep.target, dtype=float).reshape(-1, 3),
                          _space_points(space)])
    return pts[np.isfinite(pts).all(1)]


def _bounds(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` axis limits holding ``points`` with a 4 % margin, each axis at least
    30 % as long as the longest (a flat scene keeps some depth); drawn with box sides
    ``hi - lo`` the three axes share one scale."""
    lo, hi = points.min(0), points.max(0)
    centre, half = (lo + hi) / 2.0, (hi - lo) / 2.0 * 1.04
    half = np.maximum(half, max(0.3 * float(half.max()), 1e-3))
    return centre - half, centre + half


def bend_normal(space: Any) -> np.ndarray | None:
    """``(3,)`` the unit normal of the plane that best fits the space's centerline (the
    direction it varies least in: the last right singular vector of the centred points),
    turned up (``z >= 0``); ``None`` where there is no centerline or it is straight (no
    bend plane)."""
    c = _space(space).guide_line()
    if c is None or space.planar:
        return None
    c = np.asarray(c, dtype=float)
    if len(c) < 3:
        return None
    _, sv, vt = np.linalg.svd(c - c.mean(0), full_matrices=False)
    if sv[1] <= 1e-9 * max(float(sv[0]), 1e-300):
        return None
    n = vt[-1]
    return -n if n[2] < 0 or (n[2] == 0 and n[1] < 0) else n


#: [deg] the perspective view's tilt off the bend plane's normal (some depth shows)
_TILT = 20.0


def _view(points: np.ndarray, base: np.ndarray, normal: np.ndarray | None = None
          ) -> tuple[float, float]:
    """``(elevation, azimuth)`` [deg] of a camera on ``points``.

    With a bend plane (``normal``, :func:`bend_normal`): looking along its normal, tilted
    20 deg up (toward the arm's root ``base`` where the plane is near horizontal), so
    that the bends show as bends, not tangled over one another. Without one: the elevation that of
    the normal of the points' best-fitting plane, held between 20 and 60 deg; the azimuth
    broadside to their main horizontal spread, turned 25 deg, from the side of ``base``.
    """
    x = points - points.mean(0)
    if normal is not None:
        up = np.array([0.0, 0.0, 1.0]) - normal[2] * normal
        if np.linalg.norm(up) > 0.3:  # a steep bend plane: tilt up, the camera above
            side = up / np.linalg.norm(up)
        else:  # a flat one: tilt toward the arm's root
            main = np.linalg.svd(x - (x @ normal)[:, None] * normal, full_matrices=False)[2][0]
            side = np.cross(normal, main)
            side = -side if side @ (base - points.mean(0)) < 0 else side
        tilt = math.radians(_TILT)
        d = math.cos(tilt) * normal + math.sin(tilt) * side
        elev = math.degrees(math.asin(float(np.clip(d[2], -1.0, 1.0))))
        return elev, math.degrees(math.atan2(float(d[1]), float(d[0])))
    n = np.linalg.svd(x, full_matrices=False)[2][-1]
    elev = float(np.clip(np.degrees(np.arcsin(min(1.0, abs(float(n[2]))))), 20.0, 60.0))
    _, v = np.linalg.eigh(x[:, :2].T @ x[:, :2])
    side = np.array([-v[1, -1], v[0, -1]])  # normal to the main horizontal direction
    toward = base[:2] - points[:, :2].mean(0)
    side = -side if side @ toward < 0 else side
    azim = float(np.degrees(np.arctan2(side[1], side[0]))) + 25.0
    return elev, azim


def projection_axes(space: Any, points: np.ndarray) -> tuple[tuple[int, int], tuple[int, int]]:
    """The two coordinate planes of the orthographic views, as pairs of axis indices
    (0 x, 1 y, 2 z): first the one seen along the coordinate axis nearest the bend
    plane's normal (the plane the bends lie in), then along the next nearest. Without a
    bend plane, the normal of the best-fitting plane of ``points`` ``(N, 3)``."""
    n = bend_normal(space)
    if n is None:
        n = np.linalg.svd(points - points.mean(0), full_matrices=False)[2][-1]
    order = [int(i) for i in np.argsort(-np.abs(n), kind="stable")]

    def kept(drop: int) -> tuple[int, int]:
        a, b = (i for i in range(3) if i != drop)
        return a, b

    return kept(order[0]), kept(order[1])


# ---------------------------------------------------------------- matplotlib
def _draw_space_3d(ax: Any, space: Any) -> None:
    """The space on a 3-D axes, under everything else (zorder 1), role by role of its
    :meth:`surfaces`."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    d: Surfaces = _space(space).surfaces()
    if d.tube is not None:
        s = d.tube
        ax.plot_surface(s[..., 0], s[..., 1], s[..., 2], color=_WALL, alpha=0.16,
                        linewidth=0, shade=True, zorder=1)
    if d.bulkhead is not None:
        b = d.bulkhead
        ax.plot_surface(b[..., 0], b[..., 1], b[..., 2], color="0.35", alpha=0.25,
                        linewidth=0, zorder=1)
        for ring in (b[0], b[1]):
            ax.plot(*ring.T, color="0.25", lw=0.8, zorder=1)
    if d.axis_line is not None:
        ax.plot(*np.asarray(d.axis_line, dtype=float).T, ":", color="0.45", lw=0.8, zorder=1)
    if (tri := d.triangles) is not None:
        ax.add_collection3d(Poly3DCollection(tri, facecolor=_WALL, edgecolor="0.55",
                                             linewidths=0.2, alpha=0.16, zorder=1))
    if d.walls is not None:
        q = wall_quads(d.walls, d.half_height)
        ax.add_collection3d(Poly3DCollection(q, facecolor=_WALL, edgecolor="none",
                                             alpha=0.2, zorder=1))
        for w in np.asarray(d.walls, dtype=float):
            ax.plot(*w.T, color="0.15", lw=1.4, zorder=1)


#: major ticks on the side of the 3-D box that looks longest; the others get fewer in
#: proportion to how long they look (at least two), so that labels do not run together
_TICKS = 6


def _equal_scales(ax: Any, lo: np.ndarray, hi: np.ndarray) -> None:
    """Limits ``lo``..``hi`` on a box of sides ``hi - lo``: one scale on all axes."""
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(float(v) for v in hi - lo))


def _spaced_ticks(ax: Any, side: np.ndarray, elev: float, azim: float) -> None:
    """Ticks on each side of the box in proportion to its length as seen from the camera
    at ``elev``, ``azim`` [deg] (its length times the sine of its angle to the view
    direction): a side seen end-on gets two ticks, not a pile of labels."""
    from matplotlib.ticker import FixedLocator, MaxNLocator

    e, a = math.radians(elev), math.radians(azim)
    d = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    seen = np.asarray(side, dtype=float) * np.sqrt(np.clip(1.0 - d**2, 0.0, 1.0))
    lims = (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())
    for axis, length, (lo, hi) in zip((ax.xaxis, ax.yaxis, ax.zaxis), seen, lims, strict=True):
        bins = math.floor(_TICKS * float(length) / float(seen.max()))
        if bins >= 2:
            axis.set_major_locator(MaxNLocator(nbins=bins, min_n_ticks=2))
        else:  # seen nearly end-on: a label at either end only
            ticks = [t for t in MaxNLocator(nbins=2).tick_values(lo, hi) if lo <= t <= hi]
            axis.set_major_locator(FixedLocator([ticks[0], ticks[-1]]))


def draw_episode_3d(ax: Any, ep: Episode, space: Any, *, every: int | None = None,
                    title: str | None = None) -> Any:
    """The space, the arm's snapshots, the planned path and the target trail on a 3-D
    axes (``projection="3d"``), on equal scales, with a legend below it.

    Snapshots (:func:`snapshot_steps`) are coloured by control step (viridis, start
    dark), drawn in time order over the space; a collided run draws the arm at its
    first contact in magenta with a cross at the contact point. Returns the colour
    mapping of the snapshots (a ScalarMappable) for a colour bar.
    """
    plt = _plt()
    from matplotlib.patches import Patch

    ax.computed_zorder = False  # the arm over the see-through space, from any view
    _draw_space_3d(ax, space)
    T = len(ep.theta)
    norm = plt.Normalize(0, max(1, T - 1))
    cmap = plt.get_cmap(_CMAP)
    ax.plot(*np.asarray(ep.path, dtype=float).T, "--", color=_PATH, lw=1.1, zorder=2,
            label="planned path")
    ax.plot(*np.asarray(ep.target, dtype=float).T, color=_TARGET, lw=1.4, alpha=0.8,
            zorder=2, label="target trail p_d")
    for t in snapshot_steps(T, every):
        ax.plot(*np.asarray(ep.joints[t], dtype=float).T, "-o", color=cmap(norm(t)),
                lw=1.1, ms=2.0, alpha=0.9, zorder=3)
    ax.plot(*np.asarray(ep.joints[0, 0], dtype=float)[:, None], "ks", ms=5, zorder=4,
            label="base")
    ax.plot([], [], "-o", color=cmap(0.5), lw=1.1, ms=2.0, label="arm (colour: step)")
    k = first_contact(ep)
    if k is not None:
        ax.plot(*np.asarray(ep.joints[k], dtype=float).T, "-o", color=_CONTACT, lw=1.8,
                ms=2.5, zorder=5)
        c = contact_point_3d(ep, space, k)
        label = f"contact (step {k}; arm then: magenta)"
        if c is not None:
            ax.plot(*c[:, None], "X", color=_CONTACT, mec="black", ms=9, zorder=6, label=label)
        else:
            ax.plot([], [], "-o", color=_CONTACT, label=label)
    handles, labels = ax.get_legend_handles_labels()
    handles.append(Patch(facecolor=_WALL, alpha=0.4, label=f"{space.kind} walls"))
    pts = _drawn_points(ep, space)
    lo, hi = _bounds(pts)
    _equal_scales(ax, lo, hi)
    view = _view(pts, np.asarray(ep.joints[0, 0], dtype=float), bend_normal(space))
    ax.view_init(*view)
    _spaced_ticks(ax, hi - lo, *view)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(_fill(title or episode_title(ep, space), ax), fontsize=_TITLE_PT)
    ax.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1),
              ncol=3, frameon=False)
    return plt.cm.ScalarMappable(norm=norm, cmap=cmap)


def _project_space(ax: Any, space: Any, dims: tuple[int, int]) -> None:
    """The space seen orthographically along the axis not in ``dims``, role by role of
    its :meth:`surfaces`: a round wall as its generators (every fourth), a bulkhead's
    rings, the centre line dotted, triangles, planar walls as their segments."""
    from matplotlib.collections import PolyCollection

    i, j = dims
    d: Surfaces = _space(space).surfaces()
    if d.tube is not None:
        for k in range(0, d.tube.shape[1] - 1, 4):
            ax.plot(d.tube[:, k, i], d.tube[:, k, j], color=_WALL, lw=0.6, alpha=0.45,
                    zorder=1)
    if d.bulkhead is not None:
        for ring in d.bulkhead:
            ax.plot(ring[:, i], ring[:, j], color="0.3", lw=0.8, zorder=1)
    if d.axis_line is not None:
        c = np.asarray(d.axis_line, dtype=float)
        ax.plot(c[:, i], c[:, j], ":", color="0.45", lw=0.8, zorder=1)
    tri: Any = d.triangles
    if tri is not None:
        ax.add_collection(PolyCollection(tri[..., [i, j]], facecolor=_WALL, alpha=0.06,
                                         edgecolor="0.6", linewidths=0.2, zorder=1))
    if d.walls is not None:
        for w in np.asarray(d.walls, dtype=float):
            ax.plot(w[:, i], w[:, j], color="0.15", lw=1.4, zorder=1)


def draw_projection(ax: Any, ep: Episode, space: Any, dims: tuple[int, int], *,
                    every: int | None = None, label: str = "(b)") -> None:
    """An orthographic view of the run on a 2-D axes: the space (:func:`_project_space`),
    the arm's snapshots coloured by step as in :func:`draw_episode_3d`, the planned path,
    the target trail, the base and a collided run's pose at contact, on the coordinate
    plane ``dims`` (two of 0 x, 1 y, 2 z) at one scale."""
    plt = _plt()
    i, j = dims
    _project_space(ax, space, dims)
    T = len(ep.theta)
    norm, cmap = plt.Normalize(0, max(1, T - 1)), plt.get_cmap(_CMAP)
    path, target = np.asarray(ep.path, dtype=float), np.asarray(ep.target, dtype=float)
    ax.plot(path[:, i], path[:, j], "--", color=_PATH, lw=1.1, zorder=2)
    ax.plot(target[:, i], target[:, j], color=_TARGET, lw=1.4, alpha=0.8, zorder=2)
    for t in snapshot_steps(T, every):
        q = np.asarray(ep.joints[t], dtype=float)
        ax.plot(q[:, i], q[:, j], "-o", color=cmap(norm(t)), lw=1.0, ms=1.8, alpha=0.9,
                zorder=3)
    b = np.asarray(ep.joints[0, 0], dtype=float)
    ax.plot(b[i], b[j], "ks", ms=5, zorder=4)
    k = first_contact(ep)
    if k is not None:
        q = np.asarray(ep.joints[k], dtype=float)
        ax.plot(q[:, i], q[:, j], "-o", color=_CONTACT, lw=1.6, ms=2.2, zorder=5)
    names = "xyz"
    seen = names[3 - i - j]
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"{names[i]} [m]")
    ax.set_ylabel(f"{names[j]} [m]")
    ax.grid(alpha=0.3)
    ax.set_title(f"{label} orthographic, seen along {seen}", fontsize=_TITLE_PT)


def figure_3d(ep: Episode, space: Any, *, title: str | None = None) -> tuple[Any, Any]:
    """The figure of :func:`plot_episode_3d`, not saved: ``(figure, 3-D axes)``.

    Axes: (a) the perspective view (:func:`draw_episode_3d`) with the step colour bar,
    (b), (c) two orthographic views (:func:`draw_projection`, planes from
    :func:`projection_axes`), (d) the joint profiles (with a joint colour bar beyond
    ten joints)."""
    plt = _plt()
    fig = plt.figure(figsize=(18, 7.2))
    gs = fig.add_gridspec(2, 3, width_ratios=[1.6, 0.9, 1.1])
    a = fig.add_subplot(gs[:, 0], projection="3d")
    views = [fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[1, 1])]
    b = fig.add_subplot(gs[:, 2])
    sm = draw_episode_3d(a, ep, space, title=title)
    fig.colorbar(sm, ax=a, label="control step (arm snapshots)", shrink=0.6, pad=0.14)
    planes = projection_axes(space, _drawn_points(ep, space))
    for ax, dims, label in zip(views, planes, ("(b)", "(c)"), strict=True):
        draw_projection(ax, ep, space, dims, label=label)
    profiles_panel(b, ep, label="(d)")
    fig.tight_layout()
    return fig, a


def plot_episode_3d(ep: Episode, space: Any, path: str | Path, *,
                    title: str | None = None) -> Path:
    """Write the 3-D figure of a run: (a) the space, the arm's snapshots coloured by
    step, the planned path and the target trail (:func:`draw_episode_3d`), (b) the
    joint profiles as in :func:`hintik.plot.plot_episode`.

    The image type follows ``path``'s suffix (png, pdf, svg, ...: whatever matplotlib
    writes). ``title`` (default: :func:`hintik.plot.episode_title`) heads panel (a).
    Raises :class:`OutputError` for an unknown image type or a file that cannot be
    written, :class:`HintikError` without matplotlib.
    """
    check_image_type(path)
    fig, _ = figure_3d(ep, space, title=title)
    return _save(fig, path)


# ---------------------------------------------------------------- plotly
def html_available() -> None:
    """Raise one clear line if interactive pages cannot be written (no plotly)."""
    _go()


def _go() -> Any:
    try:
        import plotly.graph_objects as go
    except ImportError:
        raise HintikError("interactive pages need plotly: pip install 'hintik[plot]'") from None
    return go


def _surface(go: Any, s: np.ndarray, colour: str, opacity: float, name: str) -> Any:
    return go.Surface(x=s[..., 0], y=s[..., 1], z=s[..., 2], opacity=opacity, name=name,
                      colorscale=[[0.0, colour], [1.0, colour]], showscale=False,
                      hoverinfo="skip", showlegend=True)


def _space_traces(go: Any, space: Any) -> list[Any]:
    """The space as plotly traces (surfaces, a mesh, lines), role by role of its
    :meth:`surfaces`."""
    d: Surfaces = _space(space).surfaces()
    out = []
    if d.tube is not None:
        out.append(_surface(go, d.tube, _WALL, 0.25, "pipe wall"))
    if d.bulkhead is not None:
        out.append(_surface(go, d.bulkhead, "#595959", 0.35, "bulkhead"))
    if d.axis_line is not None:
        c = np.asarray(d.axis_line, dtype=float)
        out.append(go.Scatter3d(x=c[:, 0], y=c[:, 1], z=c[:, 2], mode="lines",
                                name="centerline",
                                line={"color": "#737373", "width": 2, "dash": "dot"}))
    if d.vertices is not None and d.faces is not None:
        v = np.asarray(d.vertices, dtype=float)
        f = np.asarray(d.faces, dtype=int)
        out.append(go.Mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=f[:, 0], j=f[:, 1],
                             k=f[:, 2], color=_WALL, opacity=0.3, name="mesh",
                             showlegend=True, hoverinfo="skip"))
    if d.walls is not None:
        out += _wall_traces(go, np.asarray(d.walls, dtype=float), d.half_height)
    return out


def _wall_traces(go: Any, w: np.ndarray, half_height: float) -> list[Any]:
    """Planar walls ``(W, 2, 3)``: their vertical strips and their segments."""
    q = wall_quads(w, half_height)
    v = q.reshape(-1, 3)
    base = 4 * np.arange(len(q))
    i = np.concatenate([base, base])
    j = np.concatenate([base + 1, base + 2])
    k = np.concatenate([base + 2, base + 3])
    seg = np.full((len(w) * 3, 3), np.nan)
    seg[0::3], seg[1::3] = w[:, 0], w[:, 1]
    return [go.Mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=i, j=j, k=k, color=_WALL,
                      opacity=0.3, name="walls", showlegend=True, hoverinfo="skip"),
            go.Scatter3d(x=seg[:, 0], y=seg[:, 1], z=seg[:, 2], mode="lines",
                         line={"color": "#262626", "width": 3}, showlegend=False)]


def _arm(go: Any, pts: np.ndarray, step: int) -> Any:
    return go.Scatter3d(x=pts[:, 0], y=pts[:, 1], z=pts[:, 2], mode="lines+markers",
                        name="arm", line={"color": ARM_HTML, "width": 9},
                        marker={"color": ARM_HTML, "size": 3.5},
                        hovertemplate=f"step {step}<br>(%{{x:.3f}}, %{{y:.3f}}, %{{z:.3f}}) m"
                        "<extra>arm</extra>")


def _contact_traces(go: Any, ep: Episode, space: Any) -> list[Any]:
    """A collided run's arm at its first contact (magenta) and the contact point."""
    k = first_contact(ep)
    if k is None:
        return []
    pts = np.asarray(ep.joints[k], dtype=float)
    out = [go.Scatter3d(x=pts[:, 0], y=pts[:, 1], z=pts[:, 2], mode="lines+markers",
                        name=f"arm at contact (step {k})",
                        line={"color": _CONTACT, "width": 5},
                        marker={"color": _CONTACT, "size": 2.5})]
    c = contact_point_3d(ep, space, k)
    if c is not None:
        out.append(go.Scatter3d(x=c[:1], y=c[1:2], z=c[2:], mode="markers", name="contact",
                                marker={"color": _CONTACT, "size": 7, "symbol": "x",
                                        "line": {"color": "black", "width": 1}}))
    return out


def _slider(steps: list[int], active: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """The time slider and the play / pause buttons over frames named by step."""
    now = {"mode": "immediate", "frame": {"duration": 0, "redraw": True},
           "transition": {"duration": 0}}
    slider = {"active": active, "pad": {"t": 30}, "len": 0.85, "x": 0.15,
              "currentvalue": {"prefix": "control step ", "font": {"color": "#2a3f5f"}},
              "font": {"color": "rgba(0,0,0,0)"},  # up to 200 steps: no tick labels
              "steps": [{"label": str(t), "method": "animate", "args": [[str(t)], now]}
                        for t in steps]}
    play = {"fromcurrent": True, "frame": {"duration": 40, "redraw": True},
            "transition": {"duration": 0}}
    buttons = {"type": "buttons", "direction": "left", "showactive": False, "x": 0.0, "y": 0.0,
               "xanchor": "left", "yanchor": "top", "pad": {"t": 30, "r": 10},
               "buttons": [{"label": "play", "method": "animate", "args": [None, play]},
                           {"label": "pause", "method": "animate",
                            "args": [[None], {**now, "mode": "immediate"}]}]}
    return slider, buttons


def episode_figure_html(ep: Episode, space: Any, *, title: str | None = None,
                        max_frames: int = 200) -> Any:
    """The plotly figure of :func:`write_html` (a ``plotly.graph_objects.Figure``).

    Traces: the space, the planned path, the target trail, the base, and the arm
    (frame origins joined, colour :data:`ARM_HTML`), which the frames move: one frame
    per drawn step (at most ``max_frames``, evenly spread, the first and last
    included), named by the step. The figure opens at the last step.
    """
    go = _go()
    T = len(ep.theta)
    steps = sorted(set(np.linspace(0, T - 1, min(T, max(2, max_frames))).round().astype(int)))
    joints = np.asarray(ep.joints, dtype=float)
    path, target = np.asarray(ep.path, dtype=float), np.asarray(ep.target, dtype=float)
    traces = _space_traces(go, space) + [
        go.Scatter3d(x=path[:, 0], y=path[:, 1], z=path[:, 2], mode="lines",
                     name="planned path", line={"color": _PATH, "width": 4, "dash": "dash"}),
        go.Scatter3d(x=target[:, 0], y=target[:, 1], z=target[:, 2], mode="lines",
                     name="target trail p_d", line={"color": _TARGET, "width": 3}),
        go.Scatter3d(x=joints[0, :1, 0], y=joints[0, :1, 1], z=joints[0, :1, 2],
                     mode="markers", name="base",
                     marker={"color": "black", "size": 5, "symbol": "square"}),
    ]
    traces += _contact_traces(go, ep, space)
    arm = len(traces)
    traces.append(_arm(go, joints[steps[-1]], steps[-1]))
    frames = [go.Frame(name=str(t), data=[_arm(go, joints[t], t)], traces=[arm])
              for t in steps]
    slider, buttons = _slider([int(t) for t in steps], len(steps) - 1)
    pts = _drawn_points(ep, space)
    lo, hi = _bounds(pts)
    box = {f"{a}axis": {"range": [lo[i], hi[i]], "title": f"{a} [m]"}
           for i, a in enumerate("xyz")}
    ratio = (hi - lo) / float((hi - lo).max())
    elev, azim = np.radians(_view(pts, joints[0, 0], bend_normal(space)))
    eye = 2.0 * np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim),
                          np.sin(elev)])
    head = (title or episode_title(ep, space)).replace("\n", "<br>")
    fig = go.Figure(data=traces, frames=frames)
    fig.update_layout(title={"text": head, "font": {"size": 13}},
                      scene={**box, "aspectmode": "manual",
                             "aspectratio": dict(zip("xyz", ratio.tolist(), strict=True)),
                             "camera": {"eye": dict(zip("xyz", eye.tolist(), strict=True))}},
                      sliders=[slider], updatemenus=[buttons],
                      legend={"x": 0.0, "y": 1.0, "bgcolor": "rgba(255,255,255,0.6)"},
                      margin={"l": 0, "r": 0, "t": 70, "b": 0}, template="plotly_white")
    return fig


def write_html(ep: Episode, space: Any, path: str | Path, *, title: str | None = None,
               max_frames: int = 200) -> Path:
    """Write a self-contained interactive page of a run: the space (pipe, mesh or
    walls), the planned path, the target trail and the arm over time with a time
    slider and play / pause (:func:`episode_figure_html`).

    plotly.js is inlined, so the page opens from the file in any browser with no
    server and no network (about 5 MB). Raises :class:`HintikError` without plotly
    (``pip install 'hintik[plot]'``), :class:`OutputError` if the file cannot be
    written.
    """
    fig = episode_figure_html(ep, space, title=title, max_frames=max_frames)
    p = Path(path)
    try:
        fig.write_html(p, include_plotlyjs=True, full_html=True, auto_play=False,
                       config={"displaylogo": False, "responsive": True})
    except OSError as exc:
        raise OutputError(f"{p}: cannot write ({exc.strerror or exc})") from None
    return p

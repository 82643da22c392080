"""The arm: a serial chain read from URDF (eqs. 5-6, 41).

The URDF is parsed and validated with yourdfpy; the pytorch-kinematics serial
chain is then built from yourdfpy's float64 data rather than from the URDF text,
because pytorch-kinematics parses origins in float32 and defaults a missing
``<axis>`` to z, where the URDF specification says x.
"""

from __future__ import annotations

import io
import logging
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytorch_kinematics as pk
import torch
from lxml import etree

from hintik.catalog import bundled_robots
from hintik.catalog import robots_dir as _robots_dir
from hintik.errors import RobotError, resolve_file, short_list, shown

__all__ = ["Arm", "Kinematics", "bundled_robots", "resolve_robot"]

_SUPPORTED = {
    "revolute": "revolute",
    "continuous": "revolute",
    "prismatic": "prismatic",
    "fixed": "fixed",
}


#: [m] joint origins beyond this are rejected: the kinematics would overflow
_FAR = 1e9


def resolve_robot(robot: str | Path) -> Path:
    """A bundled robot's name or a path to a URDF file -> the file's path."""
    return resolve_file(robot, folder=_robots_dir(), suffix=".urdf", kind="URDF",
                        error=RobotError,
                        unknown_hint=f"bundled robots: {short_list(bundled_robots())}",
                        choices=bundled_robots())


#: numeric attributes of a joint's elements, with how many numbers each holds
_NUMBERS = {
    "origin": (("xyz", 3), ("rpy", 3)),
    "axis": (("xyz", 3),),
    "limit": (("lower", 1), ("upper", 1), ("effort", 1), ("velocity", 1)),
    "mimic": (("multiplier", 1), ("offset", 1)),
}


def _local(el: etree._Element) -> str | None:
    """An element's tag without its namespace (``None`` for comments and the like)."""
    return etree.QName(el).localname if isinstance(el.tag, str) else None


def _check_elements(xml: etree._Element, where: str) -> None:
    """The URDF's links and joints, checked before yourdfpy reads them.

    yourdfpy's own errors do not say which joint or attribute is wrong; these do.
    """
    seen: dict[str, set[str]] = {"link": set(), "joint": set()}
    for el in xml:
        kind = _local(el)
        if kind not in seen:
            continue
        name = el.get("name")
        if not name:
            raise RobotError(f"{where}: a <{kind}> has no name (line {el.sourceline})")
        if name in seen[kind]:
            raise RobotError(f"{where}: {kind} {shown(name, 40)!r} is defined twice")
        seen[kind].add(name)
        if kind == "link":
            continue
        label = f"{where}: joint {shown(name, 40)!r}"
        if not el.get("type"):
            raise RobotError(f"{label} has no type (line {el.sourceline})")
        subs = {_local(c): c for c in el}
        for role in ("parent", "child"):
            if role not in subs or not subs[role].get("link"):
                raise RobotError(f"{label} has no <{role} link=...> (line {el.sourceline})")
        for tag, attrs in _NUMBERS.items():
            sub = subs.get(tag)
            if sub is None:
                continue
            for attr, count in attrs:
                text = sub.get(attr)
                if text is None:
                    continue
                try:
                    ok = len([float(v) for v in text.split()]) == count
                except ValueError:
                    ok = False
                if not ok:
                    what = "a number" if count == 1 else f"{count} numbers"
                    raise RobotError(
                        f'{label}: <{tag} {attr}="{shown(text, 20)}"> must be {what} '
                        f"(line {sub.sourceline})"
                    )


def _check_xml(data: bytes, where: str) -> None:
    """The URDF text: well-formed XML with a ``<robot>`` root and well-formed elements."""
    parser = etree.XMLParser(resolve_entities=False, no_network=True)
    try:
        xml = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        msg = shown(exc.msg or "empty", 80)
        at = "" if "line" in msg else f", line {exc.lineno}"
        raise RobotError(f"{where}: not well-formed XML ({msg}{at})") from None
    if xml is None or not isinstance(xml.tag, str) or etree.QName(xml).localname != "robot":
        tag = "nothing" if xml is None else f"<{shown(xml.tag, 30)}>"
        raise RobotError(f"{where}: not a URDF (the root element is {tag}, not <robot>)")
    if xml.get("name") is None:
        raise RobotError(f"{where}: the <robot> has no name (line {xml.sourceline})")
    if not any(_local(el) == "link" for el in xml):
        raise RobotError(f"{where}: the URDF has no links")
    _check_elements(xml, where)


def _load_urdf(data: bytes, where: str) -> Any:
    """The URDF read by yourdfpy (no meshes, no scene graph): its ``URDF`` object."""
    import yourdfpy  # local: importing it pulls trimesh, which is slow to load

    log = logging.getLogger("yourdfpy")
    level = log.level
    log.setLevel(logging.CRITICAL)  # its warnings would be extra stderr lines
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")  # NaN origins are reported below, by joint
            return yourdfpy.URDF.load(
                io.BytesIO(data),
                build_scene_graph=False,
                load_meshes=False,
                load_collision_meshes=False,
            )
    except Exception as exc:  # yourdfpy raises assorted errors for bad URDF content
        lines = str(exc).strip().splitlines()
        msg = shown(lines[0], 100) if lines else type(exc).__name__
        raise RobotError(f"{where}: not a valid URDF ({msg})") from None
    finally:
        log.setLevel(level)


def _tree(
    robot: Any, where: str
) -> tuple[list[str], dict[str, Any], dict[str, list[Any]], dict[str, list[Any]]]:
    """The robot's link names, each link's parent joint, child joints and further parents.

    A link with two parent joints (a closed loop) keeps its first as its parent; the
    others are returned by link, for the caller to refuse where they touch the chain.
    Raises :class:`RobotError` for no links or a joint naming an undefined link.
    """
    links = [link.name for link in robot.links]
    if not links:
        raise RobotError(f"{where}: the URDF has no links")
    by_child: dict[str, Any] = {}  # yourdfpy Joint objects
    children: dict[str, list[Any]] = {name: [] for name in links}
    extra: dict[str, list[Any]] = {}
    for j in robot.joints:
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in children:
                raise RobotError(
                    f"{where}: joint {j.name!r}: {role} link {link!r} is not defined"
                )
        if j.child in by_child:
            extra.setdefault(j.child, []).append(j)
        else:
            by_child[j.child] = j
        children[j.parent].append(j)
    return links, by_child, children, extra


def _two_parents(link: str, by_child: dict[str, Any], extra: dict[str, list[Any]],
                 where: str) -> RobotError:
    """The error for ``link``, which has more than one parent joint (a closed loop)."""
    names = short_list([by_child[link].name] + [j.name for j in extra[link]], 3)
    return RobotError(
        f"{where}: link {link!r} has two parent joints ({names}): a closed loop; "
        f"hintik needs a serial chain"
    )


def _path_to(link: str, root: str, by_child: dict[str, Any]) -> list | None:
    """The joints from ``root`` down to ``link``, root first; ``None`` if not below it."""
    path: list = []
    seen = set()
    while link != root:
        if link in seen or link not in by_child:
            return None
        seen.add(link)
        joint = by_child[link]
        path.append(joint)
        link = joint.parent
    return path[::-1]


def _top(link: str, by_child: dict[str, Any], where: str) -> str:
    """The topmost ancestor of ``link`` (itself when it has no parent joint)."""
    seen = {link}
    start = link
    while link in by_child:
        link = by_child[link].parent
        if link in seen:
            raise RobotError(f"{where}: the joints above link {start!r} form a loop")
        seen.add(link)
    return link


def _leaves(links: list[str], by_child: dict[str, Any], children: dict[str, list[Any]],
            root_link: str) -> tuple[list[str], list[str]]:
    """The leaves below ``root_link``, and those that could end the chain.

    The candidates have a movable joint above them and no mimic or unsupported one;
    the one with most movable joints above it comes first.
    """
    leaves: list[str] = []
    ranked: list[tuple[int, int, str]] = []
    for name in links:
        path = None if children[name] or name == root_link else _path_to(name, root_link, by_child)
        if not path:
            continue
        leaves.append(name)
        movable = sum(j.type != "fixed" for j in path)
        if movable and all(j.type in _SUPPORTED and j.mimic is None for j in path):
            ranked.append((-movable, len(ranked), name))
    return leaves, [name for *_, name in sorted(ranked)]


def _ends(
    links: list[str],
    by_child: dict[str, Any],
    children: dict[str, list[Any]],
    root_link: str | None,
    end_link: str | None,
    where: str,
) -> tuple[str, str]:
    """The chain's root and end links: as given (checked), else the single root / leaf.

    With an end link and no root link, the root is the end link's topmost ancestor:
    links and trees beside the chain do not count.
    """
    if end_link is not None and end_link not in children:
        raise RobotError(
            f"{where}: unknown end link {shown(end_link, 40)!r}; links: {short_list(links, 6)}"
        )
    if root_link is None and end_link is not None:
        root_link = _top(end_link, by_child, where)
    elif root_link is None:
        roots = [name for name in links if name not in by_child]
        if len(roots) != 1:
            raise RobotError(
                f"{where}: expected one root link, found {len(roots)}"
                + (f": {short_list(roots, 6)}" if roots else " (the joints form a loop)")
            )
        root_link = roots[0]
    elif root_link not in children:
        raise RobotError(
            f"{where}: unknown root link {shown(root_link, 40)!r}; "
            f"links: {short_list(links, 6)}"
        )
    if end_link is None:
        leaves, candidates = _leaves(links, by_child, children, root_link)
        if len(leaves) != 1:
            shown_leaves = short_list(candidates or leaves, 4) or "none"
            raise RobotError(
                f"{where}: the chain branches (leaves: {shown_leaves}); "
                f"name the end link (end_link=, --end-link)"
            )
        end_link = leaves[0]
    return root_link, end_link


def _chain_joints(
    by_child: dict[str, Any], extra: dict[str, list[Any]], root_link: str, end_link: str,
    where: str,
) -> list[Any]:
    """The joints from the root to the end link, each supported and none a mimic.

    Branches off the chain (fingers, tool and sensor frames, a ``world`` link) and
    whatever joints they hold are ignored: they do not move the chain's frames.
    """
    chain_joints = _path_to(end_link, root_link, by_child)
    if chain_joints is None:
        raise RobotError(f"{where}: end link {end_link!r} is not below root link {root_link!r}")
    for j in chain_joints:
        if j.child in extra:
            raise _two_parents(j.child, by_child, extra, where)
        if j.type not in _SUPPORTED:
            raise RobotError(
                f"{where}: joint {j.name!r} on the chain {root_link!r} -> {end_link!r} is "
                f"{shown(j.type, 20)}; hintik supports "
                f"revolute, continuous, prismatic and fixed joints"
            )
        if j.mimic is not None:
            raise RobotError(
                f"{where}: joint {j.name!r} mimics {j.mimic.joint!r}; mimic "
                f"joints are not supported on the chain {root_link!r} -> {end_link!r}"
            )
    return chain_joints


def _origins(joints: list[Any], where: str) -> list[np.ndarray]:
    """Every joint's ``(4, 4)`` origin transform (float64), checked finite and not too far."""
    origins = []
    for j in joints:
        T = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=np.float64)
        if not np.all(np.isfinite(T)):
            raise RobotError(f"{where}: joint {j.name!r}: origin is not finite")
        if np.abs(T[:3, 3]).max() > _FAR:
            raise RobotError(f"{where}: joint {j.name!r}: origin is beyond {_FAR:.0e} m")
        origins.append(T)
    return origins


def _axes(movable: list[Any], where: str) -> np.ndarray:
    """``(n, 3)`` unit axes of the movable joints (x where the URDF gives none)."""
    axes = []
    for j in movable:
        axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
        scale = float(np.abs(axis).max()) if axis.shape == (3,) else math.nan
        if not math.isfinite(scale) or scale == 0.0:
            raise RobotError(
                f"{where}: joint {j.name!r}: axis must be a non-zero finite vector"
            )
        axis = axis / scale  # scaled first: the norm of a huge or tiny axis is exact
        axes.append(axis / np.linalg.norm(axis))
    return np.stack(axes)


def _limits(movable: list[Any], where: str) -> tuple[np.ndarray, np.ndarray]:
    """``(lower (n,), upper (n,))`` [rad or m] of the movable joints; +-inf where unlimited."""
    lower, upper = [], []
    for j in movable:
        lim = j.limit
        if j.type == "continuous" or lim is None:
            lo, hi = -math.inf, math.inf
        else:
            lo = -math.inf if lim.lower is None else float(lim.lower)
            hi = math.inf if lim.upper is None else float(lim.upper)
        if math.isnan(lo) or math.isnan(hi):
            raise RobotError(f"{where}: joint {j.name!r}: a limit is not a number")
        if lo == math.inf or hi == -math.inf:
            raise RobotError(f"{where}: joint {j.name!r}: limits [{lo}, {hi}] leave the joint "
                             "no finite position")
        if lo > hi:
            raise RobotError(f"{where}: joint {j.name!r}: lower limit {lo} > upper limit {hi}")
        lower.append(lo)
        upper.append(hi)
    return np.asarray(lower), np.asarray(upper)


@dataclass(frozen=True)
class Kinematics:
    """Forward kinematics and the positional Jacobian at one batch of configurations.

    Attributes:
        points: ``(B, F, 3)`` [m] origin of every frame along the chain, root first,
            end link last, in base coordinates; consecutive points are the link segments.
        jacobian: ``(B, 3, n)`` [m/rad] positional Jacobian of the end link's origin (eq. 6).
        rotation: ``(B, 3, 3)`` end link orientation in base coordinates (R_0^e of eq. 2).
    """

    points: torch.Tensor
    jacobian: torch.Tensor
    rotation: torch.Tensor

    @property
    def ee(self) -> torch.Tensor:
        """``(B, 3)`` [m] end-effector position."""
        return self.points[:, -1]

    def rows(self, index: torch.Tensor) -> Kinematics:
        """The configurations ``index`` (``(B',)`` long) of the batch."""
        return Kinematics(points=self.points[index], jacobian=self.jacobian[index],
                          rotation=self.rotation[index])


class Arm:
    """A serial arm from a URDF, with batched forward kinematics and Jacobian.

    Args:
        urdf: a path to a URDF file, the URDF text (``bytes``, or a ``str`` starting
            with ``<``), or a bundled robot's name.
        end_link: the end link; by default the tree's single leaf.
        root_link: the root link; by default the URDF's root (with ``end_link``, the
            end link's topmost ancestor).
        dtype: dtype of the reference chain (float64 by default); calls follow their input's.

    Raises:
        RobotError: unreadable or malformed URDF, a tree with several leaves and no
            ``end_link``, floating / planar / mimic joints or a closed loop on the chain,
            an unknown link, an end link not below the root, zero length.

    Branches off the chain from the root to the end link (fingers, tool, flange and
    sensor frames, a ``world`` link above the base) are ignored, and so are the
    joints on them, mimic and floating ones included.
    """

    def __init__(
        self,
        urdf: str | Path | bytes,
        *,
        end_link: str | None = None,
        root_link: str | None = None,
        dtype: torch.dtype = torch.float64,
    ) -> None:
        if isinstance(urdf, (bytes, bytearray)):
            data, where = bytes(urdf), "<urdf bytes>"
        elif isinstance(urdf, str) and urdf.lstrip().startswith("<"):
            data, where = urdf.encode("utf-8", "surrogateescape"), "<urdf text>"
        elif not isinstance(urdf, (str, Path)):
            raise RobotError(
                f"a robot is a URDF path, URDF text or a bundled name, not {type(urdf).__name__}"
            )
        else:
            path = resolve_robot(urdf)
            where = str(path)
            try:
                data = path.read_bytes()
            except OSError as exc:
                raise RobotError(f"{where}: cannot read ({exc.strerror})") from None
        for what, link in (("end_link", end_link), ("root_link", root_link)):
            if link is not None and not isinstance(link, str):
                raise RobotError(f"{where}: {what} must be a link name, not {link!r}")
        self.source = where
        self._build(data, where, end_link, root_link)
        self._dtype = dtype
        self._chains: dict[tuple[torch.dtype, str], pk.SerialChain] = {}
        self._chain(dtype, torch.device("cpu"))
        reach = self.reach
        if not math.isfinite(reach):
            raise RobotError(f"{where}: the arm's link lengths are not finite")
        if reach <= 1e-12:
            raise RobotError(
                f"{where}: the arm {self.root_link!r} -> {self.end_link!r} has zero length "
                f"(every joint origin is at zero); links need a positive length"
            )

    # ------------------------------------------------------------------ parsing
    def _build(self, data: bytes, where: str, end_link: str | None, root_link: str | None) -> None:
        """Read and check the URDF ``data``; set the chain's names, origins, axes, limits."""
        _check_xml(data, where)
        robot = _load_urdf(data, where).robot
        self.name: str = robot.name or Path(where).stem
        links, by_child, children, extra = _tree(robot, where)
        if extra and end_link is None:
            raise _two_parents(next(iter(extra)), by_child, extra, where)
        root_link, end_link = _ends(links, by_child, children, root_link, end_link, where)
        chain_joints = _chain_joints(by_child, extra, root_link, end_link, where)
        self.root_link: str = root_link
        self.end_link: str = end_link
        self._joints = chain_joints
        #: yourdfpy's links by name (their ``collisions`` give the bodies: hintik.robot.bodies)
        self._links: dict[str, Any] = {lk.name: lk for lk in robot.links}
        self._origins = _origins(chain_joints, where)
        movable = [j for j in chain_joints if j.type != "fixed"]
        if not movable:
            raise RobotError(
                f"{where}: the chain {root_link!r} -> {end_link!r} has no movable joint"
            )
        self._axes = _axes(movable, where)
        self.joint_names: list[str] = [j.name for j in movable]
        self.frame_names: list[str] = [root_link] + [j.child for j in chain_joints]
        self.joint_types: list[str] = [_SUPPORTED[j.type] for j in movable]
        self._lower, self._upper = _limits(movable, where)

    def _chain(self, dtype: torch.dtype, device: torch.device) -> pk.SerialChain:
        key = (dtype, str(device))
        chain = self._chains.get(key)
        if chain is not None:
            return chain
        f64 = torch.float64
        root = pk.Frame(self.root_link, link=pk.Link(self.root_link), joint=pk.Joint())
        parent = root
        axis_iter = iter(self._axes)
        for j, T in zip(self._joints, self._origins, strict=True):
            jtype = _SUPPORTED[j.type]
            axis = torch.tensor(next(axis_iter) if jtype != "fixed" else (0.0, 0.0, 1.0), dtype=f64)
            offset = pk.Transform3d(matrix=torch.tensor(T, dtype=f64), dtype=f64)
            frame = pk.Frame(
                j.child,
                link=pk.Link(j.child),
                joint=pk.Joint(j.name, offset=offset, joint_type=jtype, axis=axis, dtype=f64),
            )
            parent.children = [frame]
            parent = frame
        chain = pk.SerialChain(pk.Chain(root, dtype=f64), self.end_link, self.root_link, dtype=f64)
        if dtype != f64 or device.type != "cpu":
            chain = chain.to(dtype=dtype, device=device)
        if chain.n_joints != self.dof:
            raise RobotError(
                f"{self.source}: internal chain has {chain.n_joints} joints, expected {self.dof}"
            )
        self._chains[key] = chain
        return chain

    # ------------------------------------------------------------------ properties
    @property
    def dof(self) -> int:
        """Number of movable joints n."""
        return len(self.joint_names)

    @property
    def n_frames(self) -> int:
        """Number of frames F along the chain, root and end link included."""
        return len(self.frame_names)

    def limits(
        self, dtype: torch.dtype = torch.float64, device: torch.device | str | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint limits ``(lower (n,), upper (n,))`` [rad or m]; +-inf where unlimited."""
        return (
            torch.tensor(self._lower, dtype=dtype, device=device),
            torch.tensor(self._upper, dtype=dtype, device=device),
        )

    @property
    def segment_lengths(self) -> np.ndarray:
        """``(F-1,)`` [m] length of every segment between consecutive frame origins at zero pose.

        For revolute chains these lengths do not depend on the pose.
        """
        pts = self.fk(torch.zeros(1, self.dof, dtype=torch.float64))[0].numpy()
        return np.linalg.norm(np.diff(pts, axis=0), axis=1)

    @property
    def link_lengths(self) -> np.ndarray:
        """``(n,)`` [m] a_j of eq. (3): from movable joint j to the next one (or the end)."""
        seg = self.segment_lengths
        owner = self._segment_owner()
        out = np.zeros(self.dof)
        for s, j in enumerate(owner):
            if j >= 0:
                out[j] += seg[s]
        return out

    def _segment_owner(self) -> list[int]:
        """For every segment, the index of the movable joint that rotates it last (-1: none)."""
        owner, current = [], -1
        k = 0
        for j in self._joints:
            if j.type != "fixed":
                current = k
                k += 1
            owner.append(current)
        # Segment s runs from frame s to frame s+1 (the child of joint s) along joint s's
        # origin, expressed in frame s: it turns with the last movable joint before joint s.
        return [-1] + owner[:-1]

    @property
    def joint_frames(self) -> list[int]:
        """Index, along the frames, of the frame at each movable joint (its child link)."""
        return [i + 1 for i, j in enumerate(self._joints) if j.type != "fixed"]

    @property
    def joint_axes(self) -> np.ndarray:
        """``(n, 3)`` unit axis of each movable joint in its own (child link) frame."""
        return self._axes.copy()

    @property
    def axis_z_sign(self) -> np.ndarray:
        """``(n,)`` sign of each joint axis along z (planar arms: +1 or -1)."""
        return np.where(self._axes[:, 2] < 0, -1.0, 1.0)

    @property
    def sweep_radius(self) -> np.ndarray:
        """``(n,)`` [m] r_j: an upper bound of the distance from joint j to any later point.

        Every point of the arm moves at most ``sum_j |dtheta_j| r_j`` in a joint step;
        prismatic joints count 1 per metre of travel.
        """
        seg = self.segment_lengths
        out = []
        for t, f in zip(self.joint_types, self.joint_frames, strict=True):
            out.append(1.0 if t == "prismatic" else float(seg[f:].sum()))
        return np.asarray(out)

    @property
    def reach(self) -> float:
        """[m] an upper bound of the root-to-end-link distance (sum of segment lengths)."""
        return float(self.segment_lengths.sum())

    @property
    def is_planar(self) -> bool:
        """True when every joint axis is along z and every origin lies in z = 0."""
        ax_ok = np.allclose(np.abs(self._axes[:, 2]), 1.0, atol=1e-12)
        pos_ok = all(
            abs(T[2, 3]) < 1e-12 and np.allclose(T[2, :3], [0, 0, 1], atol=1e-12)
            for T in self._origins
        )
        return bool(ax_ok and pos_ok)

    @property
    def kind(self) -> str:
        """``"planar"`` or ``"spatial"``: what a controller or hint generator declares it
        serves (their ``arms``: ``"planar"``, ``"spatial"`` or ``"any"``)."""
        return "planar" if self.is_planar else "spatial"

    def served_by(self, arms: str) -> bool:
        """Whether a component declaring ``arms`` (``"planar"``, ``"spatial"``, ``"any"``)
        serves this arm."""
        return arms == "any" or arms == self.kind

    @property
    def task_dims(self) -> int:
        """m of eq. (5): 2 for a planar arm (x, y), 3 otherwise."""
        return 2 if self.is_planar else 3

    def __repr__(self) -> str:
        return (
            f"Arm({self.name!r}, dof={self.dof}, frames={self.n_frames}, "
            f"root={self.root_link!r}, end={self.end_link!r})"
        )

    # ------------------------------------------------------------------ kinematics
    def _prep(self, theta: torch.Tensor) -> tuple[torch.Tensor, pk.SerialChain]:
        theta = torch.as_tensor(theta)
        if not theta.is_floating_point():
            theta = theta.to(self._dtype)
        if theta.ndim == 1:
            theta = theta.unsqueeze(0)
        if theta.ndim != 2 or theta.shape[1] != self.dof:
            raise ValueError(f"theta must be (B, {self.dof}), got {tuple(theta.shape)}")
        return theta, self._chain(theta.dtype, theta.device)

    def fk(self, theta: torch.Tensor) -> torch.Tensor:
        """Positions of every frame along the chain.

        Args:
            theta: ``(B, n)`` [rad] joint angles (``(n,)`` is promoted to ``(1, n)``).

        Returns:
            ``(B, F, 3)`` [m] frame origins in base coordinates, root first.
        """
        theta, chain = self._prep(theta)
        T = chain.forward_kinematics_tensor(theta)  # (F, B, 4, 4)
        return T[:, :, :3, 3].transpose(0, 1)

    def transforms(self, theta: torch.Tensor) -> torch.Tensor:
        """Pose of every frame along the chain.

        Args:
            theta: ``(B, n)`` [rad] joint angles (``(n,)`` is promoted to ``(1, n)``).

        Returns:
            ``(B, F, 4, 4)`` homogeneous transforms from each frame to the root link,
            root first (frames as in :attr:`frame_names`).
        """
        theta, chain = self._prep(theta)
        return chain.forward_kinematics_tensor(theta).transpose(0, 1)

    def axes_in_base(self, transforms: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Each movable joint's unit axis and a point on it, in base coordinates.

        Args:
            transforms: ``(B, F, 4, 4)`` from :meth:`transforms`.

        Returns:
            ``(axes (B, n, 3), origins (B, n, 3))``: joint j turns (or slides) about
            ``axes[:, j]`` through ``origins[:, j]``, its child frame's origin.
        """
        T = transforms[:, self.joint_frames]  # (B, n, 4, 4)
        local = torch.as_tensor(self._axes, dtype=T.dtype, device=T.device)  # (n, 3)
        return (T[..., :3, :3] @ local[None, :, :, None])[..., 0], T[..., :3, 3]

    def point_jacobian(self, transforms: torch.Tensor, point: torch.Tensor,
                       segment: torch.Tensor) -> torch.Tensor:
        """``(B, 3, n)`` positional Jacobian of a point fixed to the arm.

        Column j is ``a_j x (point - o_j)`` for a revolute joint and ``a_j`` for a
        prismatic one (:meth:`axes_in_base`), where joint j moves the point's segment (the
        segment from frame ``segment`` to the next, fixed in frame ``segment``: joints
        whose frame index is at most ``segment``), 0 otherwise. The end link's origin
        (``segment = F - 1``) gives :meth:`jacobian`.

        Args:
            transforms: ``(B, F, 4, 4)``; point: ``(B, 3)`` [m]; segment: ``(B,)`` long.
        """
        axes, origins = self.axes_in_base(transforms)
        rev = torch.linalg.cross(axes, point[:, None, :] - origins, dim=-1)
        prismatic = torch.tensor([t == "prismatic" for t in self.joint_types],
                                 device=axes.device)
        cols = torch.where(prismatic[None, :, None], axes, rev)
        frames = torch.tensor(self.joint_frames, device=axes.device)
        moves = frames[None, :] <= segment[:, None]
        return cols.masked_fill(~moves[..., None], 0.0).transpose(1, 2)

    def kinematics(self, theta: torch.Tensor) -> Kinematics:
        """Frame positions, end-effector Jacobian and orientation from one FK pass.

        Args:
            theta: ``(B, n)`` [rad].
        """
        theta, chain = self._prep(theta)
        T = chain.forward_kinematics_tensor(theta)
        J = chain.jacobian_tensor(theta, all_transforms=T)[:, :3]
        return Kinematics(
            points=T[:, :, :3, 3].transpose(0, 1), jacobian=J, rotation=T[-1, :, :3, :3]
        )

    def jacobian(self, theta: torch.Tensor) -> torch.Tensor:
        """``(B, 3, n)`` [m/rad] positional Jacobian of the end link origin (eq. 6)."""
        return self.kinematics(theta).jacobian

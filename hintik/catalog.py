"""The bundled robots and spaces, read without torch: their names and folders, and what
``hintik list`` shows of each (a robot's joints and end link from its URDF's XML, a
space's kind and start poses from its JSON).

:class:`hintik.Arm` and :meth:`hintik.Space.load` read the same files in full; this
module only looks, so that ``hintik list`` and ``hintik --help`` start without torch.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

__all__ = ["robots_dir", "spaces_dir", "bundled_robots", "bundled_spaces", "RobotInfo",
           "robot_info", "SpaceInfo", "space_info", "KIND_WORDS"]

#: a space's ``kind`` (``Space.kind``) in the words ``hintik list`` uses
KIND_WORDS = {"planar": "planar tube", "pipe": "pipe", "mesh": "mesh"}


def robots_dir() -> Path:
    """The bundled ``robots/`` folder: inside the installed package, or beside it in a checkout."""
    installed = Path(str(resources.files("hintik"))) / "robots"
    if installed.is_dir():
        return installed
    return Path(__file__).resolve().parent.parent / "robots"


def spaces_dir() -> Path:
    """The bundled spaces' folder (``hintik/data/spaces``)."""
    return Path(str(resources.files("hintik"))) / "data" / "spaces"


def bundled_robots() -> list[str]:
    """Names of the bundled robots (``planar3``, ...)."""
    return sorted(p.stem for p in robots_dir().glob("*.urdf"))


def bundled_spaces() -> list[str]:
    """Names of the bundled spaces (the paper's scenarios and the suite)."""
    return sorted(p.stem for p in spaces_dir().glob("*.json"))


@dataclass(frozen=True)
class RobotInfo:
    """A URDF at a glance: the chain from its root link to its single leaf.

    Attributes:
        name: the robot's name (the URDF's ``robot name``).
        joints: degrees of freedom on the chain (its joints that are not ``fixed``).
        end_link: the chain's end link (the URDF's only leaf; ``None`` if it has several).
    """

    name: str
    joints: int | None
    end_link: str | None


def robot_info(path: str | Path) -> RobotInfo:
    """The joints and end link of the URDF at ``path``, from its XML alone.

    A tree with several leaves has no end link without ``end_link=`` (as for
    :class:`hintik.Arm`): ``end_link`` and ``joints`` are ``None`` then.
    """
    root = ET.parse(path).getroot()
    links = [e.get("name", "") for e in root.findall("link")]
    parent_of = {}  # child link -> (parent link, joint type)
    for j in root.findall("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is not None and child is not None:
            parent_of[child.get("link", "")] = (parent.get("link", ""), j.get("type", ""))
    parents = {p for p, _ in parent_of.values()}
    leaves = [name for name in links if name not in parents]
    if len(leaves) != 1:
        return RobotInfo(root.get("name", ""), None, None)
    joints, link, seen = 0, leaves[0], set()
    while link in parent_of and link not in seen:  # up to the root (a loop is Arm's to refuse)
        seen.add(link)
        link, kind = parent_of[link]
        joints += kind != "fixed"
    return RobotInfo(root.get("name", ""), joints, leaves[0])


@dataclass(frozen=True)
class SpaceInfo:
    """A space file at a glance.

    Attributes:
        kind: ``"planar"``, ``"pipe"`` or ``"mesh"``, as :attr:`hintik.Space.kind` says
            once loaded (:data:`KIND_WORDS` has them in words).
        start_poses: the suggested start pose per robot name [deg; m if prismatic].
    """

    kind: str
    start_poses: dict[str, list[float]]


def space_info(path: str | Path) -> SpaceInfo:
    """The kind and start poses of the space file at ``path`` (a JSON file)."""
    data = json.loads(Path(path).read_text())
    kind = "pipe" if "pipe" in data else "mesh" if "mesh" in data else "planar"
    poses = {str(r): [float(v) for v in p] for r, p in (data.get("start_poses") or {}).items()}
    return SpaceInfo(kind, poses)

"""Write the bundled snake arm, ``robots/snake.urdf``.

Sixteen links of 0.1 m joined by two-axis (universal) joints: at every node a yaw
joint about the local z axis and, at the same point, a pitch joint about the new
local y axis, both limited to +-75 deg; the tool frame sits at the end of the last
link with its x axis along it (the sensor's forward axis). The chain is fixed to a
mount at (0.2, 0, 0.6), heading +x, 0.4 m before the bundled pipes' mouth at
(0.6, 0, 0.6): all 32 joints are revolute (no insertion axis), so the snake enters
by uncoiling the 1.6 m of body it holds outside (up to about 1.2 m deep).
Run:

    python scripts/make_snake.py
"""

from __future__ import annotations

import math
from pathlib import Path

OUT = Path(__file__).resolve().parent.parent / "robots" / "snake.urdf"

LINKS = 16
LINK_LENGTH = 0.1  # [m]
LIMIT = math.radians(75.0)  # [rad]
MOUNT = (0.2, 0.0, 0.6)  # [m]

HEADER = f"""<?xml version="1.0"?>
<!-- snake: a {LINKS}-link snake arm ({2 * LINKS} revolute joints), written by
     scripts/make_snake.py. Links of {LINK_LENGTH} m joined by two-axis (universal)
     joints: at every node a yaw joint about the local z axis and, at the same
     point, a pitch joint about the new local y axis, both +-75 deg; the tool frame
     ends the last link with its x axis along it. The chain is fixed to a mount at
     ({MOUNT[0]}, {MOUNT[1]}, {MOUNT[2]}), heading +x, 0.4 m before the bundled pipes' mouth at
     (0.6, 0, 0.6): no insertion (prismatic) axis, the snake enters by uncoiling the
     {LINKS * LINK_LENGTH:.1f} m of body it holds outside. eq. (3) in the 0.25 m pipes:
     d_r / (2 a) > 1, so psi_max = 90 deg; in the 0.15 m pipe psi_max = 48.6 deg. -->
<robot name="snake">
"""


def _joint(name: str, parent: str, child: str, xyz: str, axis: str) -> str:
    return (f'  <joint name="{name}" type="revolute">\n'
            f'    <parent link="{parent}"/><child link="{child}"/>\n'
            f'    <origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>\n'
            f'    <limit lower="{-LIMIT!r}" upper="{LIMIT!r}" effort="10" velocity="1.0"/>\n'
            f"  </joint>\n")


def urdf() -> str:
    """The snake's URDF text."""
    links = ["base_link", "mount"]
    for k in range(1, LINKS + 1):
        links += [f"link{k}_yaw", f"link{k}"]
    links.append("tool")
    out = [HEADER] + [f'  <link name="{name}"/>\n' for name in links]
    out.append('  <joint name="mount_joint" type="fixed">\n'
               '    <parent link="base_link"/><child link="mount"/>\n'
               f'    <origin xyz="{MOUNT[0]} {MOUNT[1]} {MOUNT[2]}" rpy="0 0 0"/>\n'
               "  </joint>\n")
    parent = "mount"
    for k in range(1, LINKS + 1):
        xyz = "0 0 0" if k == 1 else f"{LINK_LENGTH} 0 0"
        out.append(_joint(f"yaw{k}", parent, f"link{k}_yaw", xyz, "0 0 1"))
        out.append(_joint(f"pitch{k}", f"link{k}_yaw", f"link{k}", "0 0 0", "0 1 0"))
        parent = f"link{k}"
    out.append('  <joint name="tool_joint" type="fixed">\n'
               f'    <parent link="{parent}"/><child link="tool"/>\n'
               f'    <origin xyz="{LINK_LENGTH} 0 0" rpy="0 0 0"/>\n'
               "  </joint>\n")
    out.append("</robot>\n")
    return "".join(out)


def main() -> None:
    OUT.write_text(urdf())
    print(OUT)


if __name__ == "__main__":
    main()

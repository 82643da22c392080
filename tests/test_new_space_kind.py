"""A new kind of space is one new file (issue 26 item 2): a box-shaped duct written here,
against the space protocol only, is loaded, simulated and drawn by hintik unedited.

The duct: an axis-aligned box ``lo``..``hi`` [m], open at its ``x = lo[0]`` face, cut
in a bulkhead (the plane ``x = lo[0]``); everything at ``x >= lo[0]`` outside the
open box is solid, everything before the bulkhead free (a square pipe).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
import torch

import hintik
from hintik.sim.spaces.drawing import Surfaces
from hintik.sim.spaces.protocol import SpaceLike, register_file_key
from hintik.sim.spaces.start_pose import round_start_pose
from hintik.sim.world import World


def _box_distance(p: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """``(B, N)`` [m] the distance of points ``(B, N, 3)`` to the duct's solid (free
    points: exact; solid points: <= 0), ``lo``, ``hi`` ``(B, 3)``."""
    lo, hi = lo[:, None], hi[:, None]
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    before = (lo[..., 0] - p[..., 0]).clamp_min(0.0)  # how far before the bulkhead
    side = half[..., 1:] - (p[..., 1:] - centre[..., 1:]).abs()  # (B, N, 2) to y, z walls
    side = torch.where(before[..., None] > 0,
                       torch.hypot(before[..., None], side.clamp_min(0.0)), side)
    return torch.minimum(side.amin(-1), hi[..., 0] - p[..., 0])


@dataclass(frozen=True)
class BoxWorld(World):
    """A batch of box ducts: the interiors' corners ``lo``, ``hi`` ``(B, 3)``."""

    lo: torch.Tensor
    hi: torch.Tensor
    samples: int = 33

    kind: ClassVar[str] = "box"

    def cast(self, origin: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
        o, d = origin[:, None].expand_as(direction), direction
        lo, hi = self.lo[:, None], self.hi[:, None]
        # before the bulkhead: to its plane (rays going back never come to anything)
        t0 = torch.where(o[..., 0] < lo[..., 0],
                         (lo[..., 0] - o[..., 0]) / d[..., 0].where(d[..., 0] > 0, 1.0),
                         torch.zeros_like(o[..., 0]))
        p = o + t0[..., None] * d
        through = ((p[..., 1:] > lo[..., 1:]) & (p[..., 1:] < hi[..., 1:])).all(-1)
        # inside: the exit of the box's slabs (out of the mouth: nothing)
        safe = torch.where(d == 0, torch.ones_like(d), d)
        exit_ = torch.where(d > 0, (hi - p) / safe, (lo - p) / safe)
        exit_ = torch.where(d == 0, torch.full_like(d, math.inf), exit_)
        first, axis = exit_.min(-1)
        out = (axis == 0) & (d[..., 0] < 0)  # out through the mouth: free ever after
        t = t0 + torch.where(through, torch.where(out, math.inf, first), 0.0)
        missed = (o[..., 0] < lo[..., 0]) & (d[..., 0] <= 0)
        return torch.where(missed, math.inf, t)

    def clearance(self, points: torch.Tensor) -> torch.Tensor:
        s = torch.linspace(0, 1, self.samples, dtype=points.dtype, device=points.device)
        a, b = points[:, :-1, None], points[:, 1:, None]
        x = (a + s[:, None] * (b - a)).flatten(1, 2)
        gap = torch.linalg.vector_norm(b - a, dim=-1).amax((1, 2)) / (self.samples - 1) / 2
        return _box_distance(x, self.lo, self.hi).amin(-1) - gap  # 1-Lipschitz


def _read(data: dict, where: str, folder: Path | None) -> BoxDuct:
    box = data["box"]
    return BoxDuct(name=data.get("name", "box"), lo=np.asarray(box["lo"], dtype=float),
                   hi=np.asarray(box["hi"], dtype=float))


@dataclass(frozen=True, eq=False)
class BoxDuct:
    """A square pipe (module docstring) of the space protocol."""

    name: str
    lo: np.ndarray
    hi: np.ndarray
    start_poses: dict[str, tuple[float, ...]] = field(default_factory=dict)

    kind: ClassVar[str] = "box"
    label: ClassVar[str] = "a box duct"

    @property
    def diameter(self) -> float:
        return float(np.min(self.hi[1:] - self.lo[1:]))

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.write_text(json.dumps({"name": self.name, "diameter": self.diameter,
                                 "box": {"lo": self.lo.tolist(), "hi": self.hi.tolist()}}))
        return p

    @classmethod
    def world_batch(cls, spaces: Any, dtype: torch.dtype = torch.float64, device: Any = None,
                    *, planar_arm: bool = False) -> BoxWorld:
        return BoxWorld(lo=torch.tensor(np.stack([s.lo for s in spaces]), dtype=dtype,
                                        device=device),
                        hi=torch.tensor(np.stack([s.hi for s in spaces]), dtype=dtype,
                                        device=device))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lo.copy(), self.hi.copy()

    def wall_distance(self, points: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(np.asarray(points, dtype=float))[None]
        return _box_distance(x, torch.as_tensor(self.lo)[None],
                             torch.as_tensor(self.hi)[None])[0].numpy()

    def inside(self, points: np.ndarray) -> np.ndarray:
        return self.wall_distance(points) > 0

    @property
    def mouth(self) -> np.ndarray:
        return np.array([self.lo[0], *(self.lo[1:] + self.hi[1:]) / 2])

    @property
    def axis(self) -> np.ndarray:
        return np.array([1.0, 0.0, 0.0])

    def guide_line(self) -> np.ndarray:
        return np.stack([self.mouth, self.mouth + (self.hi[0] - self.lo[0]) * self.axis])

    def depth_along(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points)[..., 0] - self.lo[0]

    def start_pose(self, arm: Any, depth: float | None = None, seed: Any = 0,
                   **options: Any) -> np.ndarray:
        # hintik's search in front of a round opening, checked with this kind's world
        return round_start_pose(arm, self, depth, seed, options)

    @property
    def planar(self) -> bool:
        return False

    def surfaces(self) -> Surfaces:
        """The side walls, the end wall and a frame of bulkhead about the opening."""
        (x0, y0, z0), (x1, y1, z1) = self.lo, self.hi
        quads = [[(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)],
                 [(x0, y1, z0), (x1, y1, z0), (x1, y1, z1), (x0, y1, z1)],
                 [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0)],
                 [(x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)],
                 [(x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)]]
        v = np.array(quads, dtype=float).reshape(-1, 3)
        k = 4 * np.arange(len(quads))[:, None]
        f = np.concatenate([k + [0, 1, 2], k + [0, 2, 3]])
        return Surfaces(vertices=v, faces=f)

    def contact_point(self, joints: np.ndarray) -> np.ndarray:
        s = np.linspace(0.0, 1.0, 65)[:, None, None]
        x = (joints[:-1] + s * (joints[1:] - joints[:-1])).reshape(-1, 3)
        return x[int(self.wall_distance(x).argmin())]  # type: ignore[no-any-return]


register_file_key("box", _read)
DUCT = BoxDuct("box", lo=np.array([0.6, -0.13, 0.47]), hi=np.array([1.6, 0.13, 0.73]))
#: [deg] spatial7 0.03 m before a mouth at (0.6, 0, 0.6) facing +x (pipe_bend60's pose)
THETA0 = np.radians([-0.043412, 2.74078, 0.044663, -107.669521, 0.004728, -20.401008,
                     -0.029715])


def test_the_duct_is_a_space_and_loads(tmp_path: Path) -> None:
    assert isinstance(DUCT, SpaceLike)
    back = hintik.Space.load(DUCT.save(tmp_path / "box.json"))
    assert isinstance(back, BoxDuct) and np.array_equal(back.hi, DUCT.hi)


def test_the_duct_casts_its_walls() -> None:
    """Rays from inside and before the mouth end where the duct's walls are, as a
    march along each ray finds them (a solid point by the box's definition)."""
    w = BoxDuct.world_batch([DUCT, DUCT])
    o = torch.tensor([[1.0, 0.02, 0.61], [0.4, 0.0, 0.6]], dtype=torch.float64)
    d = torch.nn.functional.normalize(torch.randn(2, 40, 3, generator=torch.Generator()
                                                  .manual_seed(0), dtype=torch.float64), dim=-1)
    t = w.cast(o, d)
    step = np.arange(0, 3, 1e-4)
    lo, hi = DUCT.lo, DUCT.hi
    for b in range(2):
        for r in range(40):
            x = o[b].numpy() + step[:, None] * d[b, r].numpy()
            hole = (np.abs(x[:, 1:] - (lo[1:] + hi[1:]) / 2) < (hi[1:] - lo[1:]) / 2).all(1)
            solid = (x[:, 0] >= lo[0]) & ~((x[:, 0] < hi[0]) & hole)
            hit = step[np.argmax(solid)] if solid.any() else math.inf
            assert abs(float(t[b, r]) - hit) < 2e-4 or (hit == math.inf and t[b, r] > 2.9)


def test_a_run_and_its_figure_in_the_duct() -> None:
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from hintik.plot3d import figure_3d

    arm = hintik.Arm("spatial7")
    ep = hintik.simulate(arm, DUCT, THETA0, hintik.RunConfig(controller="pinv", max_steps=50)
                         ).episode(0)
    assert len(ep.theta) > 10 and ep.metrics.depth > 0.05
    # every drawn pose at least its recorded clearance from the walls (sampled links)
    s = np.linspace(0, 1, 50)[:, None, None]
    for q, c in zip(ep.joints, ep.clearance, strict=True):
        x = (q[:-1] + s * (q[1:] - q[:-1])).reshape(-1, 3)
        assert DUCT.wall_distance(x).min() >= c - 1e-12
    fig, ax = figure_3d(ep, DUCT)
    fig.canvas.draw()
    walls = [c for c in ax.collections if isinstance(c, Poly3DCollection)]
    assert [len(c.get_paths()) for c in walls] == [10]  # five walls, two triangles each
    first = [ln for ln in ax.lines if len(ln.get_data_3d()[0]) == len(ep.joints[0])]
    assert any(np.allclose(np.stack(ln.get_data_3d(), 1), ep.joints[0]) for ln in first)
    import matplotlib.pyplot as plt

    plt.close(fig)


@pytest.mark.slow
def test_start_pose_in_the_duct() -> None:
    """``hintik.start_pose`` asks the duct, which runs hintik's search in front of a round
    opening and checks the pose with its own world: clear, before the mouth, facing in."""
    arm = hintik.Arm("spatial7")
    th = hintik.start_pose(arm, DUCT)
    kin = arm.kinematics(torch.as_tensor(th)[None])
    ee = kin.ee[0].numpy()
    assert np.linalg.norm(ee - (DUCT.mouth - 0.03 * DUCT.axis)) < 1e-3
    assert float(kin.rotation[0, :, 0] @ torch.as_tensor(DUCT.axis)) > math.cos(math.radians(1))
    assert float(DUCT.world_batch([DUCT]).clearance(kin.points)[0]) > 0.02

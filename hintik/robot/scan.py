"""What the robot side knows of its exploring sensor: the scan settings, a scan, and the
heading of the next segment from it (section 2).

The sensor turns gamma_y about Y_e, then sweeps gamma_z about Z_e (Fig. 1),
and measures the range along each ray (eqs. 41-42). The heading of the next
trajectory segment is the plane of maximum distance, then, in that plane, the
bisector of the angular interval whose rays reach the maximum range.

This module is the robot side's: it turns measured ranges into a heading and never
sees the space. The simulated sensor that casts the rays into a known space is
:class:`hintik.sim.sensor.ExploringSensor`; a real sensor's ranges enter through
:func:`hintik.robot.online.measured_scan`.

Decisions where the paper is silent (see ``docs/interpretation.md``):

* **Several intervals at maximum range**: the one whose bisector is closest to
  the current direction of travel (the smallest turn), ties to the widest.
* **No ray at maximum range** (a dead end or a bend closer than the range): the
  rays long enough to hold the next segment (``needed``: segment length plus
  standoff, from the planner) form the intervals instead. The longest ray would
  point into a corner of a closed end; the rays that can hold a segment are
  centred on the way on. If no ray is that long there is no opening (``ok`` is
  False) and the arm stops ``blocked``.
* **Several planes** (spatial scans): the plane with the most rays at maximum
  range, ties to the smallest ``|gamma_y|``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import torch

from hintik.errors import ConfigError

__all__ = ["SPATIAL_ELEVATION", "SensorConfig", "Sensor", "Scan", "Heading",
           "scan_directions"]


@dataclass(frozen=True)
class SensorConfig:
    """Settings of the exploring sensor.

    Attributes:
        max_range: [m] the laser's maximum range.
        sweep: [rad] total sweep of gamma_z, centred on X_e.
        step: [rad] angular step of gamma_z.
        elevation: [rad] the gamma_y planes scanned (eq. 1: each plane turned gamma_y
            about Y_s, then swept over gamma_z about Z_s). ``None`` (the default): chosen
            for the arm by :meth:`for_arm` (:class:`~hintik.OnlineIK` and
            :func:`~hintik.simulate` do): ``(0.0,)`` for a planar arm (section 5: a
            planar arm cannot follow a heading out of its plane), :data:`SPATIAL_ELEVATION`
            otherwise; a sensor on its own scans the one plane ``gamma_y = 0``.
        noise_std: [m] standard deviation of Gaussian range noise on returns (0: none).
        min_opening: [m] the shortest range that counts as an opening when no ray
            reaches ``max_range`` and the planner asks for no more.
        axis: the end link's axis the sensor looks along (the paper's X_e): ``"x"``
            (default), ``"y"``, ``"z"``, ``"-x"``, ``"-y"`` or ``"-z"``; most vendor
            URDFs point their tools along z. The sensor frame (X_s forward, Z_s the
            gamma_z sweep axis) is the end link's frame turned by :attr:`mount`.
        survey: [rad] the sweep of one wider scan taken at the start
            (:meth:`hintik.sim.sensor.ExploringSensor.survey`: the same planes and step,
            gamma_z over ``+-survey / 2``; ``2 pi``, the default: all round), or ``None``: none.
            Its hits are the robot's only measurement of the walls beside and behind
            the end-effector where it starts, those of the mouth it starts inside; the
            scan memory keeps them for the whole episode. Taken where the run has the
            scan memory or locates the mouth (:class:`~hintik.RunConfig`'s defaults).
    """

    max_range: float = 1.5
    sweep: float = math.radians(120.0)
    step: float = math.radians(1.0)
    elevation: tuple[float, ...] | None = None
    noise_std: float = 0.0
    min_opening: float = 0.1
    axis: str = "x"
    survey: float | None = 2 * math.pi

    def __post_init__(self) -> None:
        if self.axis not in _MOUNTS:
            raise ConfigError(f"sensor.axis must be one of {', '.join(_MOUNTS)}, got "
                              f"{self.axis!r}")
        for name in ("max_range", "sweep", "step"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"sensor.{name} must be a finite positive number, got {v!r}")
        if self.survey is not None and not (
                isinstance(self.survey, (int, float)) and 0 < self.survey <= 2 * math.pi):
            raise ConfigError(f"sensor.survey must be in (0, 2 pi] rad or None, got "
                              f"{self.survey!r}")
        if self.sweep > 2 * math.pi:
            raise ConfigError(f"sensor.sweep must be at most 2 pi rad, got {self.sweep}")
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0):
            raise ConfigError(f"sensor.noise_std must be >= 0, got {self.noise_std}")
        if self.elevation is not None:
            if not self.elevation:
                raise ConfigError("sensor.elevation must hold at least one angle")
            if not all(isinstance(v, (int, float)) and math.isfinite(v)
                       and abs(v) < math.pi / 2 for v in self.elevation):
                raise ConfigError(f"sensor.elevation: every gamma_y must be a finite angle "
                                  f"in (-pi/2, pi/2) rad, got {self.elevation!r}")

    @classmethod
    def two_axis(cls, planes: int = 25, spread: float = math.radians(120.0),
                 **settings: Any) -> SensorConfig:
        """The two-axis scan of eq. (1): ``planes`` gamma_y planes evenly over ``spread``
        [rad] centred on X_s (an odd count includes gamma_y = 0), each swept over
        ``sweep`` in ``step`` (``settings``: the other fields)."""
        if not (isinstance(planes, int) and planes >= 1):
            raise ConfigError(f"sensor planes must be a positive integer, got {planes!r}")
        if not (math.isfinite(spread) and 0 <= spread < math.pi):
            raise ConfigError(f"sensor spread must be in [0, pi) rad, got {spread!r}")
        if planes == 1:
            return cls(elevation=(0.0,), **settings)
        k = planes - 1
        return cls(elevation=tuple(-spread / 2 + spread * i / k for i in range(planes)),
                   **settings)

    def for_arm(self, planar: bool) -> SensorConfig:
        """These settings with ``elevation`` chosen for a planar or spatial arm where it
        is ``None``."""
        if self.elevation is not None:
            return self
        return replace(self, elevation=(0.0,) if planar else SPATIAL_ELEVATION)

    @property
    def gamma_y(self) -> torch.Tensor:
        """``(Ny,)`` [rad] the gamma_y planes (``(0.0,)`` where ``elevation`` is None)."""
        return torch.tensor(self.elevation if self.elevation is not None else (0.0,),
                            dtype=torch.float64)

    @property
    def mount(self) -> torch.Tensor:
        """``(3, 3)`` the sensor frame's axes (columns X_s, Y_s, Z_s) in the end link's
        frame: for ``x`` the identity; ``y``: (y, z, x); ``z``: (z, x, y) (a cyclic turn
        of the axes); ``-a``: that of ``a`` turned half a turn about its Z_s."""
        return torch.tensor(_MOUNTS[self.axis], dtype=torch.float64).T

    def frame(self, rotation: torch.Tensor) -> torch.Tensor:
        """``(B, 3, 3)`` the sensor's orientation in base coordinates, from the end link's
        ``rotation`` ``(B, 3, 3)`` (the same tensor for ``axis = "x"``)."""
        if self.axis == "x":
            return rotation
        return rotation @ self.mount.to(dtype=rotation.dtype, device=rotation.device)

    @property
    def gamma_z(self) -> torch.Tensor:
        """``(Nz,)`` [rad] the sweep angles, symmetric about 0."""
        return _sweep(self.sweep, self.step)

    @property
    def survey_gamma_z(self) -> torch.Tensor:
        """``(Nz',)`` [rad] the survey's sweep angles (empty without a survey); a survey all
        round does not scan the direction straight behind twice."""
        if self.survey is None:
            return torch.zeros(0, dtype=torch.float64)
        g = _sweep(self.survey, self.step)
        return g[1:] if self.survey >= 2 * math.pi - 1e-12 else g


def _sweep(sweep: float, step: float) -> torch.Tensor:
    k = max(1, int(round(sweep / step)))
    return torch.linspace(-sweep / 2, sweep / 2, k + 1, dtype=torch.float64)


#: [rad] the gamma_y planes of a spatial arm's scan by default: 25 planes over +-60 deg
SPATIAL_ELEVATION: tuple[float, ...] = tuple(math.radians(-60.0 + 5.0 * i) for i in range(25))

# the sensor frame's axes X_s, Y_s, Z_s (rows) in the end link's frame, by forward axis
_MOUNTS: dict[str, tuple[tuple[float, ...], ...]] = {
    "x": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "y": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)),
    "z": ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "-x": ((-1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    "-y": ((0.0, -1.0, 0.0), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0)),
    "-z": ((0.0, 0.0, -1.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
}


def scan_directions(gamma_y: torch.Tensor, gamma_z: torch.Tensor) -> torch.Tensor:
    """Ray directions in the end-effector frame, eq. (1): u_s = R_z(g_z) R_y(g_y) [1, 0, 0].

    Args:
        gamma_y: ``(Ny,)`` [rad]; gamma_z: ``(Nz,)`` [rad].

    Returns:
        ``(Ny, Nz, 3)`` unit vectors.
    """
    gy = gamma_y[:, None]
    gz = gamma_z[None, :]
    return torch.stack(
        [
            torch.cos(gz) * torch.cos(gy),
            torch.sin(gz) * torch.cos(gy),
            (-torch.sin(gy)).expand_as(gz * gy),
        ],
        dim=-1,
    )


@dataclass(frozen=True)
class Scan:
    """One scan of B sensors.

    Attributes:
        ranges: ``(B, Ny, Nz)`` [m].
        directions: ``(B, Ny, Nz, 3)`` unit ray directions in base coordinates.
        origin: ``(B, 3)`` [m] the end-effector position the scan was taken from.
        gamma_y: ``(Ny,)`` [rad]; gamma_z: ``(Nz,)`` [rad].
        max_range: [m].
    """

    ranges: torch.Tensor
    directions: torch.Tensor
    origin: torch.Tensor
    gamma_y: torch.Tensor
    gamma_z: torch.Tensor
    max_range: float

    @property
    def points(self) -> torch.Tensor:
        """``(B, Ny, Nz, 3)`` [m] the measured points (rays that hit nothing end at max range)."""
        return self.origin[:, None, None, :] + self.ranges[..., None] * self.directions

    @property
    def hit(self) -> torch.Tensor:
        """``(B, Ny, Nz)`` bool, True where the ray returned from a wall."""
        return self.ranges < self.max_range * (1 - 1e-9)


@dataclass(frozen=True)
class Heading:
    """The sensor's proposal for the next segment.

    Attributes:
        gamma_y, gamma_z: ``(B,)`` [rad] the angles of eq. (1) in the end-effector frame.
        direction: ``(B, 3)`` unit u_s^b = R_0^e u_s in base coordinates (eq. 2).
        opening: ``(B,)`` [m] the range along the chosen direction.
        width: ``(B,)`` [rad] angular width of the chosen interval.
        at_max: ``(B,)`` bool, True where the interval reached the maximum range.
        ok: ``(B,)`` bool, False where there is no opening.
    """

    gamma_y: torch.Tensor
    gamma_z: torch.Tensor
    direction: torch.Tensor
    opening: torch.Tensor
    width: torch.Tensor
    at_max: torch.Tensor
    ok: torch.Tensor


class Sensor:
    """The robot side of an exploring sensor: its settings and the heading of a scan.

    It never casts a ray: the scans come from a real sensor
    (:func:`~hintik.robot.online.measured_scan`) or from the simulator
    (:class:`hintik.sim.sensor.ExploringSensor`, a subclass that adds the ray casting).

    Args:
        config: sensor settings.
    """

    def __init__(self, config: SensorConfig | None = None) -> None:
        self.config = config or SensorConfig()

    def heading(
        self,
        scan: Scan,
        rotation: torch.Tensor,
        preferred: torch.Tensor | None = None,
        needed: float | None = None,
        aim: bool | torch.Tensor = False,
    ) -> Heading:
        """The bisector heading of a scan (the controller's side: it sees only ranges).

        Args:
            scan: the scan.
            rotation: ``(B, 3, 3)`` R_0^e at the time of the scan.
            preferred: ``(B, 3)`` unit direction of travel in base coordinates, used to pick
                among several intervals (default: X_e).
            needed: [m] range a ray needs to count as open when none reaches the maximum
                (default ``min_opening``).
            aim: the start's heading (``PlannerConfig.aim``; ``True``, or ``(B, 2)``
                bool: whether it may apply where the interval lies left (gamma_z > 0)
                and right of X_s, :func:`hintik.robot.online.open_sides`): where the chosen interval
                is of rays at the maximum range out to the sweep's edge and does not
                hold the ray along X_s, and that ray is open (at least ``min_opening``),
                the heading is that ray. From a start outside the mouth the rays beside
                the tube, out to the sweep's edge, reach the maximum range while those
                into it hit a cap or a bend, so the bisector of the maximum-range rays
                points into the open space beside the tube; the start pose's X_e is
                where the operator aims the arm, the way in. From inside a tube (or at
                its mouth) the rays at the sweep's edge hit its walls, unless the tube is
                wider than ``2 max_range sin(sweep / 2)`` (2.6 m by default) or turns
                sharply to either side at the start, which ``(B, 2)`` rules out: there
                the survey saw the walls beside the start (``docs/interpretation.md``).
                No ray within half a ray spacing of X_s (an even count of planes or of
                rays): no aim.
        """
        cfg = self.config
        R = scan.ranges
        B, Ny, Nz = R.shape
        dt, dev = R.dtype, R.device
        at_max = R >= cfg.max_range * (1 - 1e-9)
        need = max(cfg.min_opening, needed or 0.0)
        any_max = at_max.reshape(B, -1).any(-1)
        mask = torch.where(any_max[:, None, None], at_max, R >= need)
        # plane: most rays in the mask, ties to the smallest |gamma_y|
        count = mask.sum(-1).to(dt) - 1e-6 * scan.gamma_y.abs()[None, :]
        iy = count.argmax(-1)  # (B,)
        m = mask[torch.arange(B, device=dev), iy]  # (B, Nz)
        rng = R[torch.arange(B, device=dev), iy]
        gz = scan.gamma_z
        if preferred is None:
            pref = torch.zeros(B, dtype=dt, device=dev)
        else:
            local = torch.einsum("bji,bj->bi", rotation, preferred)  # R^T p
            pref = torch.atan2(local[:, 1], local[:, 0])
        first, last = _runs(m)  # (B, K) indices, -1 where no run
        valid = first >= 0
        f = first.clamp_min(0)
        l_ = last.clamp_min(0)
        bis = 0.5 * (gz[f] + gz[l_])  # (B, K)
        width = gz[l_] - gz[f]
        score = (bis - pref[:, None]).abs() - 1e-6 * width
        score = torch.where(valid, score, torch.full_like(score, math.inf))
        k = score.argmin(-1)
        ar = torch.arange(B, device=dev)
        g_z = bis[ar, k]
        g_y = scan.gamma_y[iy]
        w = width[ar, k]
        # range along the bisector: interpolate between the two rays around it
        pos = (g_z - gz[0]) / (gz[1] - gz[0]) if Nz > 1 else torch.zeros_like(g_z)
        lo = pos.floor().long().clamp(0, Nz - 1)
        hi = (lo + 1).clamp(max=Nz - 1)
        opening = torch.minimum(rng[ar, lo], rng[ar, hi])
        ok = valid.any(-1)
        if aim is not False:
            take, ay, az = _aim(scan, f[ar, k], l_[ar, k], g_y, ok & any_max, aim,
                                cfg.min_opening)
            g_z = torch.where(take, gz[az], g_z)
            g_y = torch.where(take, scan.gamma_y[ay], g_y)
            w = w.masked_fill(take, 0.0)
            opening = torch.where(take, R[:, ay, az], opening)
        u_local = torch.stack(
            [torch.cos(g_z) * torch.cos(g_y), torch.sin(g_z) * torch.cos(g_y), -torch.sin(g_y)],
            dim=-1,
        )
        direction = torch.einsum("bij,bj->bi", rotation, u_local)
        return Heading(
            gamma_y=g_y,
            gamma_z=g_z,
            direction=direction,
            opening=opening,
            width=w,
            at_max=any_max,
            ok=ok,
        )


def _aim(scan: Scan, first: torch.Tensor, last: torch.Tensor, g_y: torch.Tensor,
         at_max: torch.Tensor, aim: bool | torch.Tensor, min_opening: float
         ) -> tuple[torch.Tensor, int, int]:
    """Where :meth:`Sensor.heading`'s ``aim`` takes the ray along X_s: ``(B,)``
    bool, and that ray's plane and sweep index. ``first``, ``last`` ``(B,)``: the chosen
    run's ray indices, ``g_y`` its plane's angle; ``at_max``: a run at the maximum range
    was chosen; ``aim`` ``(B, 2)``: the sides (left, right of X_s) it may apply on."""
    gz = scan.gamma_z
    # the ray along X_s: the plane and the sweep angle nearest 0; none within half a ray
    # spacing of X_s (an even count of planes or of rays): no aim
    ay, az = int(scan.gamma_y.abs().argmin()), int(gz.abs().argmin())
    half = 0.5 * float((gz[1] - gz[0]).abs()) if gz.shape[0] > 1 else 0.0
    if abs(float(scan.gamma_y[ay])) > half or abs(float(gz[az])) > half:
        return torch.zeros_like(at_max), ay, az
    left, right = gz[first] > gz[az], gz[last] < gz[az]
    holds = (scan.gamma_y[ay] == g_y) & ~left & ~right
    # a run at the maximum range out to the sweep's edge: the scan looks past the walls
    # there (from inside a tube the edge rays hit its walls)
    edge = (first == 0) | (last == gz.shape[0] - 1)
    take = at_max & edge & ~holds & (scan.ranges[:, ay, az] >= min_opening)
    if isinstance(aim, torch.Tensor):
        # a run of another plane across X_s's sweep angle: both sides must be open
        take = take & torch.where(left, aim[:, 0], torch.where(right, aim[:, 1],
                                                                aim[:, 0] & aim[:, 1]))
    return take, ay, az



def _runs(mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """First and last index of every run of True along the last dim.

    Args:
        mask: ``(B, N)`` bool.

    Returns:
        ``(first, last)``, each ``(B, K)`` with K = N // 2 + 1 slots; -1 for unused slots.
    """
    B, N = mask.shape
    K = N // 2 + 1
    prev = torch.zeros_like(mask)
    prev[:, 1:] = mask[:, :-1]
    start = mask & ~prev
    rid = torch.cumsum(start.long(), dim=1) - 1  # run id at each True position
    rid = torch.where(mask, rid, torch.full_like(rid, K))  # dump slot K
    idx = torch.arange(N, device=mask.device).expand(B, N)
    first = torch.full((B, K + 1), N, dtype=torch.long, device=mask.device)
    last = torch.full((B, K + 1), -1, dtype=torch.long, device=mask.device)
    first = first.scatter_reduce(1, rid, idx, reduce="amin")
    last = last.scatter_reduce(1, rid, idx, reduce="amax")
    first, last = first[:, :K], last[:, :K]
    used = last >= 0
    return torch.where(used, first, -torch.ones_like(first)), last

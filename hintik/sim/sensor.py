"""The simulated exploring sensor: a two-axis laser scan from the end-effector into a
known space (section 2, eqs. 1, 41-42), with counter-based range noise.

The simulator's side: it casts the rays into the :class:`~hintik.sim.world.World` of the
episodes' spaces. What the robot does with a scan (its heading) is
:class:`hintik.robot.scan.Sensor`, which this class extends; the scan's types are
re-exported here.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from hintik.errors import ConfigError
from hintik.robot.scan import (
    SPATIAL_ELEVATION,
    Heading,
    Scan,
    Sensor,
    SensorConfig,
    scan_directions,
)
from hintik.sim.world import WallWorld, World

__all__ = ["SPATIAL_ELEVATION", "SensorConfig", "ExploringSensor", "Scan", "Heading",
           "scan_directions", "Sensor"]


class ExploringSensor(Sensor):
    """A simulated exploring sensor at the end-effector.

    Range noise is counter-based: the noise of ray r in episode b's k-th scan is a
    hash of (seed_b, k, r), so an episode sees the same noise alone or in any batch.

    Args:
        config: sensor settings.
        seed: seed of the range noise, one for all episodes or ``(B,)`` per episode
            (used only when ``config.noise_std > 0``).
    """

    def __init__(self, config: SensorConfig | None = None, *, seed: int | Any = 0) -> None:
        super().__init__(config)
        self._seed = seed
        self._count: torch.Tensor | None = None

    def keep(self, index: torch.Tensor) -> None:
        """Keep only the episodes ``index`` (``(B',)`` long): their seeds and scan counts."""
        seed = self._seed
        if not isinstance(seed, int):
            t = torch.as_tensor(seed, dtype=torch.int64).reshape(-1)
            if t.numel() > 1:
                self._seed = t.to(index.device)[index]
        if self._count is not None:
            self._count = self._count[index]

    def scan(
        self,
        origin: torch.Tensor,
        rotation: torch.Tensor,
        walls: torch.Tensor | World,
        wall_mask: torch.Tensor | None = None,
        rows: torch.Tensor | None = None,
    ) -> Scan:
        """Scan the space from the end-effector (the simulator's side: it knows the space).

        Args:
            origin: ``(B, 3)`` [m] end-effector position.
            rotation: ``(B, 3, 3)`` end-effector orientation R_0^e.
            walls: a :class:`~hintik.sim.world.World` of B spaces (planar walls, pipes,
                meshes), or planar walls ``(B, W, 2, 3)`` [m] with ``wall_mask`` ``(B, W)``
                bool or None.
            rows: ``(B',)`` long: the arguments are those episodes of the sensor's batch
                (only their scan counters advance); default: the whole batch. A scan's
                noise depends only on the episode's seed and its count of scans, so an
                episode scans the same in any batch.
        """
        return self._scan(origin, rotation, walls, wall_mask, rows, self.config.gamma_z)

    def survey(
        self,
        origin: torch.Tensor,
        rotation: torch.Tensor,
        walls: torch.Tensor | World,
        wall_mask: torch.Tensor | None = None,
    ) -> Scan:
        """The start's wider scan (``SensorConfig.survey``; the arguments as for
        :meth:`scan`, the whole batch). Its noise is drawn apart from the scans' (they
        see the same noise with a survey or without)."""
        if self.config.survey is None:
            raise ConfigError("ExploringSensor.survey: sensor.survey is None (no survey)")
        return self._scan(origin, rotation, walls, wall_mask, None, self.config.survey_gamma_z,
                          survey=True)

    def _scan(self, origin: torch.Tensor, rotation: torch.Tensor,
              walls: torch.Tensor | World, wall_mask: torch.Tensor | None,
              rows: torch.Tensor | None, gamma_z: torch.Tensor, survey: bool = False) -> Scan:
        cfg = self.config
        dt, dev = origin.dtype, origin.device
        gy = cfg.gamma_y.to(dtype=dt, device=dev)
        gz = gamma_z.to(dtype=dt, device=dev)
        local = scan_directions(gy, gz)  # (Ny, Nz, 3)
        Ny, Nz = local.shape[:2]
        dirs = torch.einsum("bij,yzj->byzi", rotation, local)  # (B, Ny, Nz, 3)
        B = origin.shape[0]
        world = walls if isinstance(walls, World) else WallWorld(walls, wall_mask)
        r = world.cast(origin, dirs.reshape(B, Ny * Nz, 3))
        ranges = torch.clamp(r, max=cfg.max_range).reshape(B, Ny, Nz)
        if cfg.noise_std > 0:
            seed = torch.as_tensor(self._seed, dtype=torch.int64, device=dev).reshape(-1)
            if survey:  # a count of its own (-1): the scans' counts are left as they are
                count = torch.full((B,), -1, dtype=torch.int64, device=dev)
            elif rows is None:
                if self._count is None or self._count.shape[0] != B:
                    self._count = torch.zeros(B, dtype=torch.int64, device=dev)
                count = self._count
            else:
                if self._count is None:
                    raise ValueError("scan(rows=...) needs a first scan of the whole batch")
                count = self._count[rows]
                if seed.numel() > 1:
                    seed = seed[rows]
            seed = seed.expand(B) if seed.numel() == 1 else seed
            ray = torch.arange(Ny * Nz, dtype=torch.int64, device=dev).reshape(1, Ny, Nz)
            key = (seed * 1_000_003 + count)[:, None, None] * 65_537 + ray
            noise = _gaussian(key).to(dt)
            if not survey:
                assert self._count is not None
                self._count = (self._count + 1 if rows is None
                               else self._count.index_add(0, rows, torch.ones_like(rows)))
            returned = ranges < cfg.max_range
            noisy = (ranges + cfg.noise_std * noise).clamp(0.0, cfg.max_range * (1 - 1e-6))
            ranges = torch.where(returned, noisy, ranges)
        return Scan(
            ranges=ranges,
            directions=dirs,
            origin=origin,
            gamma_y=gy,
            gamma_z=gz,
            max_range=cfg.max_range,
        )


def _mix(x: torch.Tensor) -> torch.Tensor:
    """splitmix64 finaliser on int64 (wrapping arithmetic): a counter -> 64 random bits."""
    # the constants as signed int64; >> is arithmetic on int64, so mask to a logical shift
    x = x + (0x9E3779B97F4A7C15 - (1 << 64))
    x = (x ^ ((x >> 30) & ((1 << 34) - 1))) * (0xBF58476D1CE4E5B9 - (1 << 64))
    x = (x ^ ((x >> 27) & ((1 << 37) - 1))) * (0x94D049BB133111EB - (1 << 64))
    return x ^ ((x >> 31) & ((1 << 33) - 1))


def _gaussian(key: torch.Tensor) -> torch.Tensor:
    """Standard normal float64 samples, a deterministic function of the int64 keys."""
    u1 = ((_mix(2 * key) >> 11) & ((1 << 53) - 1)).double().add(0.5) * 2.0**-53
    u2 = ((_mix(2 * key + 1) >> 11) & ((1 << 53) - 1)).double() * 2.0**-53
    return torch.sqrt(-2.0 * torch.log(u1)) * torch.cos(2 * math.pi * u2)

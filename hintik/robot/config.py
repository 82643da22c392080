"""Settings of an episode (or a batch of them): :class:`RunConfig`."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from hintik.errors import ConfigError
from hintik.robot.planner import PlannerConfig
from hintik.robot.scan import SensorConfig

__all__ = ["RunConfig", "Safety"]


@dataclass(frozen=True)
class Safety:
    """The safety settings of a run, in one place (``RunConfig.safety``).

    Attributes:
        guard: apply the guard (``reach``, ``joint_step``, ``joint_limit``, ``tracking``,
            and for hint controllers ``cone`` and ``clearance``); ``False`` runs a
            controller as it is, ended only by reach, divergence, collision or the step
            limit: how the paper's variants are measured.
        max_joint_step: [rad] the guard's limit on one joint step.
        tracking_tol: [m] the guard's limit on |p_d - p| after a step.
        cone_margin: fraction of d_r / 2 an inside link may stray from the path (guard).
        scan_memory: the guard also keeps every link one ray spacing (``sensor.max_range
            * sensor.step``) from the wall points of the robot's recent scans
            (``clearance``; hint controllers, with the cone). On by default, with the
            planner's corridor; :meth:`RunConfig.without_safety` turns both off.
        locate_mouth: the cone and the opening start where the first scan and the survey
            put the mouth (:func:`hintik.robot.online.mouth_arc`: the nearest wall hit ahead
            within a diameter of the way in), not at the path's start: from a start
            outside, the links may swing in front of the mouth (free space the scans saw;
            the scan memory keeps them off its walls). It needs the start's survey
            (``sensor.survey``): without one the mouth stays at the path's start, since
            the forward scan alone cannot tell a start inside from one outside. On by
            default; :meth:`RunConfig.without_safety` turns it off.
        backoff: where the guard refuses a step, the step is tried again with its
            self-motion (the part in the Jacobian's null space: the hint's
            reconfiguration) halved, up to this many times, before the episode stops
            (:meth:`hintik.robot.guard.Guard.decide`); 0: it stops at once. On by default;
            :meth:`RunConfig.without_safety` sets 0.
    """

    guard: bool = True
    max_joint_step: float = math.radians(2.0)
    tracking_tol: float = 1e-3
    cone_margin: float = 0.9
    scan_memory: bool = True
    locate_mouth: bool = True
    backoff: int = 3

    def __post_init__(self) -> None:
        if not isinstance(self.backoff, int) or isinstance(self.backoff, bool) or not (
                0 <= self.backoff <= 30):
            raise ConfigError(f"backoff must be an integer in [0, 30], got {self.backoff!r}")
        for name in ("max_joint_step", "tracking_tol", "cone_margin"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a finite positive number, got {v!r}")


#: the names of :class:`Safety`'s settings (``RunConfig`` takes and shows them too)
SAFETY_SETTINGS = tuple(f.name for f in fields(Safety))


@dataclass(frozen=True)
class RunConfig:
    """Settings of an episode (or a batch of them).

    Attributes:
        controller: registry name (``hintik.robot.controllers.CONTROLLERS``).
        controller_options: keyword options of the controller.
        hint: hint generator name (``hintik.robot.hints.HINTS``); used by hint controllers.
        hint_options: keyword options of the hint generator.
        sensor, planner: their settings.
        max_steps: control steps at most (entrance included).
        entrance: reconfigure toward the hint, holding the end-effector, before going in.
        entrance_tol: [rad] the entrance ends when max |theta_h - theta| is below this.
        entrance_steps: the entrance ends after this many steps at most.
        hysteresis: [m] of the inside/outside decision (r of the paper).
        safety: the safety settings (:class:`Safety`: the guard, its limits and backoff,
            the scan memory, the mouth's place). Each of them may also be given by its
            own name, ``RunConfig(guard=False)`` for ``RunConfig(safety=Safety(guard=
            False))``, and read so (``config.guard``).
        seed: seed of the controller's initial weights and the sensor noise.
        eval_block: the simulator certifies the motions against the walls every
            ``eval_block`` control steps, all of them at once (the robot side never sees
            the walls, so nothing it does depends on when): an episode is cut exactly at
            its first contact, as with 1, the step-by-step check. ``None`` (the default):
            16 for a batch of fewer than 256 episodes (a step of one episode costs about a
            tenth less), 1 for larger ones (where it gains nothing: docs/speed.md).
    """

    controller: str = "hint-nn"
    controller_options: dict[str, Any] = field(default_factory=dict)
    hint: str = "path"
    hint_options: dict[str, Any] = field(default_factory=dict)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    max_steps: int = 2000
    entrance: bool = True
    entrance_tol: float = 1e-3
    entrance_steps: int = 400
    hysteresis: float = 0.01
    seed: int = 0
    eval_block: int | None = None
    safety: Safety = field(default_factory=Safety)

    def __post_init__(self) -> None:
        if self.eval_block is not None and not (
                isinstance(self.eval_block, int) and self.eval_block >= 1):
            raise ConfigError(f"eval_block must be an integer >= 1 or None, got "
                              f"{self.eval_block!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or not (
            0 <= self.seed < 2**63
        ):
            raise ConfigError(f"seed must be an integer in [0, 2**63), got {self.seed!r}")
        if not isinstance(self.safety, Safety):
            raise ConfigError(f"safety must be a hintik.robot.config.Safety, got "
                              f"{type(self.safety).__name__}")
        if self.max_steps < 1:
            raise ConfigError(f"max_steps must be >= 1, got {self.max_steps}")

    def with_safety(self) -> RunConfig:
        """These settings with the safety measures on (the defaults have them;
        this turns them on in settings made without them; ``docs/safety.md``): the
        planner's corridor check
        (``planner.corridor = cone_margin``: a segment the latest scan shows blocked within
        the corridor the links need is shortened or a ``dead_end``, a turn sharper than the
        longest link can follow is a ``sharp_turn``) and the scan memory (the guard keeps
        every link off the wall points the recent scans hit: ``clearance``), with a survey
        all round at the start (``sensor.survey = 2 pi``: the walls beside and behind
        where the arm starts, the mouth's when it starts inside, are in that memory all
        episode long), the guard's backoff (``backoff``: a refused step is tried again
        with its self-motion halved before the episode stops) and the first heading along
        the start's aim (``planner.aim``), and the ``path`` hint's error in its links' angles
        (its default ``metric``, where :meth:`without_safety` set ``"joint"``)."""
        survey = self.sensor.survey if self.sensor.survey is not None else 2 * math.pi
        hint_options = ({k: v for k, v in self.hint_options.items() if k != "metric"}
                        if self.hint == "path" else self.hint_options)
        s = self.safety
        return replace(self, planner=replace(self.planner, corridor=s.cone_margin, aim=True),
                       hint_options=hint_options, sensor=replace(self.sensor, survey=survey),
                       safety=replace(s, scan_memory=True, locate_mouth=True,
                                      backoff=s.backoff or Safety.backoff))

    def without_safety(self) -> RunConfig:
        """These settings without the safety measures: no corridor check
        (``planner.corridor = None``), no scan memory, no survey, the cone from the path's
        start, no backoff, the bisector's first heading, and the ``path`` hint's error in
        joint space (``metric="joint"``). As the paper is written (where its guard has a
        cone at all): for comparisons
        (``benchmarks/safety.py --before``); it collides in random tubes
        (``docs/safety.md``)."""
        hint_options = ({**self.hint_options, "metric": "joint"} if self.hint == "path"
                        else self.hint_options)
        return replace(self, planner=replace(self.planner, corridor=None, aim=False),
                       hint_options=hint_options, sensor=replace(self.sensor, survey=None),
                       safety=replace(self.safety, scan_memory=False, locate_mouth=False,
                                      backoff=0))

    # each safety setting read by its own name too (``config.guard``: ``config.safety.guard``)

    @property
    def guard(self) -> bool:
        """``safety.guard``."""
        return self.safety.guard

    @property
    def max_joint_step(self) -> float:
        """``safety.max_joint_step`` [rad]."""
        return self.safety.max_joint_step

    @property
    def tracking_tol(self) -> float:
        """``safety.tracking_tol`` [m]."""
        return self.safety.tracking_tol

    @property
    def cone_margin(self) -> float:
        """``safety.cone_margin``."""
        return self.safety.cone_margin

    @property
    def scan_memory(self) -> bool:
        """``safety.scan_memory``."""
        return self.safety.scan_memory

    @property
    def locate_mouth(self) -> bool:
        """``safety.locate_mouth``."""
        return self.safety.locate_mouth

    @property
    def backoff(self) -> int:
        """``safety.backoff``."""
        return self.safety.backoff


_dataclass_init = RunConfig.__init__


@functools.wraps(_dataclass_init)
def _init(self: RunConfig, *args: Any, **settings: Any) -> None:
    # a safety setting given by its own name (RunConfig(guard=False), replace(c, backoff=0))
    # goes into ``safety``
    named = {k: settings.pop(k) for k in SAFETY_SETTINGS if k in settings}
    if named:
        settings["safety"] = replace(settings.get("safety") or Safety(), **named)
    _dataclass_init(self, *args, **settings)


RunConfig.__init__ = _init  # type: ignore[method-assign]

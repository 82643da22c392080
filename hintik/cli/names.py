"""The built-in names the command line offers (controllers, hint generators, planners),
for its help texts without importing torch; the registries themselves
(:data:`hintik.CONTROLLERS`, :data:`hintik.HINTS`, :data:`hintik.robot.planner.PLANNERS`)
decide what a name means, and a test checks that these are theirs."""

from __future__ import annotations

__all__ = ["CONTROLLERS", "HINTS", "PLANNERS"]

CONTROLLERS = ("distance", "dls", "hint-nn", "hint-nn-paper", "hint-pinv", "nullspace", "pinv")
HINTS = ("fuzzy-paper", "fuzzy-tuned", "path", "path3d")
PLANNERS = ("bisector", "centered")

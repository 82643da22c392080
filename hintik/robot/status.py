"""How an episode ends, and why it was stopped: the codes every stage of the loop shares.

An episode is ``running`` until one of the others: ``reached`` (the planned depth),
``blocked`` (the guard or the planner stopped it, with a reason), ``collided`` (the
evaluation found contact), ``diverged`` (the controller's state is unusable) or
``max_steps``. Inside the loop both are ``(B,)`` long tensors indexing these tables.
"""

from __future__ import annotations

__all__ = ["STATUS", "REASONS", "RUNNING", "REACHED", "BLOCKED", "COLLIDED", "DIVERGED",
           "MAX_STEPS", "reason_code", "add_reason"]

STATUS = ("running", "reached", "blocked", "collided", "diverged", "max_steps")
#: the ``blocked`` reasons by code: hintik's own, then those of users' limits
#: (:func:`add_reason`; a code is this process's, the reason's name is what results keep)
REASONS: list[str] = ["", "reach", "tracking", "joint_step", "joint_limit", "cone", "no_opening",
                      "dead_end", "sharp_turn", "clearance"]
RUNNING, REACHED, BLOCKED, COLLIDED, DIVERGED, MAX_STEPS = range(len(STATUS))


def reason_code(reason: str) -> int:
    """The code of a ``blocked`` reason (``''``: none)."""
    return REASONS.index(reason)


def add_reason(reason: str) -> int:
    """The code of ``reason``, a new one where it is not yet known (a user's limit)."""
    if reason not in REASONS:
        REASONS.append(reason)
    return REASONS.index(reason)

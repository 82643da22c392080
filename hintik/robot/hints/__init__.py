"""Hint generators: theta_h, an approximate collision-free configuration (section 3.1).

* ``path`` (the default, :mod:`hintik.robot.hints.path`): follow-the-leader on the planned
  path.
* ``path3d`` (:mod:`hintik.robot.hints.spatial`): follow-the-leader for any serial chain in
  3-D, by damped least squares on the frames' positions; built with the arm
  (``make_hint("path3d", arm=arm)``).
* ``fuzzy-paper`` / ``fuzzy-tuned`` (:mod:`hintik.robot.hints.fuzzy`): the Sugeno models of
  section 4.1 (see :mod:`hintik.robot.fuzzy`), with the paper's parameters or parameters
  fitted by gradient.

:mod:`hintik.robot.hints.base` holds what every generator sees (:class:`HintContext`), their
base class, the registry (:data:`HINTS`, :func:`register_hint`, :func:`make_hint`) and
the conversion of link angles to a joint-space hint. Importing this package registers
the built-in generators.
"""

from hintik.robot.hints.base import (
    HINTS,
    HintContext,
    HintGenerator,
    hint_for,
    link_angles,
    link_metric,
    make_hint,
    register_hint,
    to_joint_hint,
    wrap,
)
from hintik.robot.hints.fuzzy import (
    FuzzyHintGenerator,
    FuzzyPaper,
    FuzzyTuned,
    fuzzy_inputs,
    tuned_path,
)
from hintik.robot.hints.path import PathHint, inside_from_arc, place_behind
from hintik.robot.hints.spatial import SpatialPathHint, frame_jacobians, frame_targets

__all__ = [
    "HintContext",
    "HintGenerator",
    "HINTS",
    "register_hint",
    "make_hint",
    "hint_for",
    "inside_from_arc",
    "place_behind",
    "link_angles",
    "to_joint_hint",
    "link_metric",
    "PathHint",
    "SpatialPathHint",
    "frame_jacobians",
    "frame_targets",
    "wrap",
    "FuzzyHintGenerator",
    "FuzzyPaper",
    "FuzzyTuned",
    "fuzzy_inputs",
    "tuned_path",
]

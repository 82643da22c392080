"""Controllers, by registry name (see :data:`CONTROLLERS`).

:mod:`hintik.robot.controllers.base` holds the interface and the registry; the built-ins are
in :mod:`~hintik.robot.controllers.classical` (``pinv``, ``dls``, ``nullspace``,
``hint-pinv``), :mod:`hintik.sim.distance` (``distance``, the simulator's, imported on
first use) and
:mod:`~hintik.robot.controllers.hint_nn` (``hint-nn``, ``hint-nn-paper``). Importing this
package registers them.
"""

from hintik.robot.controllers import classical as _classical  # noqa: F401  (registers)
from hintik.robot.controllers.base import (
    CONTROLLERS,
    Controller,
    Registry,
    StepInput,
    StepOutput,
    make_controller,
    register,
)

# the map-aware reference is the simulator's: listed here, imported when first asked for
CONTROLLERS.add_lazy("distance", "hintik.sim.distance")

from hintik.robot.controllers import hint_nn as _hint_nn  # noqa: E402, F401  (registers)
from hintik.robot.linalg import damped_pinv  # noqa: E402

__all__ = [
    "CONTROLLERS",
    "Controller",
    "Registry",
    "StepInput",
    "StepOutput",
    "damped_pinv",
    "make_controller",
    "register",
]

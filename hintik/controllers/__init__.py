"""Controllers, by registry name (see :data:`CONTROLLERS`).

:mod:`hintik.controllers.base` holds the interface and the registry; the built-ins are
in :mod:`~hintik.controllers.classical` (``pinv``, ``dls``, ``nullspace``,
``hint-pinv``), :mod:`~hintik.controllers.distance` (``distance``) and
:mod:`~hintik.controllers.hint_nn` (``hint-nn``, ``hint-nn-paper``). Importing this
package registers them.
"""

from hintik.controllers import classical as _classical  # noqa: F401  (registers)
from hintik.controllers import distance as _distance  # noqa: F401  (registers)
from hintik.controllers import hint_nn as _hint_nn  # noqa: F401  (registers)
from hintik.controllers.base import (
    CONTROLLERS,
    Controller,
    StepInput,
    StepOutput,
    make_controller,
    register,
)
from hintik.linalg import damped_pinv

__all__ = [
    "CONTROLLERS",
    "Controller",
    "StepInput",
    "StepOutput",
    "damped_pinv",
    "make_controller",
    "register",
]

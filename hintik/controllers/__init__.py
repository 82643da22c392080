"""Controllers, by registry name (see :data:`CONTROLLERS`)."""

from hintik.controllers import classical as _classical  # noqa: F401  (registers)
from hintik.controllers import distance as _distance  # noqa: F401  (registers)
from hintik.controllers import network as _network  # noqa: F401  (registers)
from hintik.controllers.base import (
    CONTROLLERS,
    Controller,
    StepInput,
    StepOutput,
    damped_pinv,
    make_controller,
    register,
)

__all__ = [
    "CONTROLLERS",
    "Controller",
    "StepInput",
    "StepOutput",
    "damped_pinv",
    "make_controller",
    "register",
]

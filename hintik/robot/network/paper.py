"""The paper's variant of the online update (``variant="paper"``, section 4.2 as written).

It trains on the Cartesian error alone: ``e = dp - J Z3`` (eq. 30), the cost
``E = 1/2 |e|^2`` (eqs. 31-32), ``delta_3 = J^T e`` (eq. 35); the back-propagation of
eqs. (36)-(40) and the momentum of eq. (33) are shared with the hint variant
(:class:`~hintik.robot.network.update.OnlineNetwork`). An episode stops when
``|dp - J Z3| <= tol``. Its null-space motion is never trained.

Angles inside the network are in degrees by default (input ``dtheta_h``, output ``Z3``,
``J`` in m/deg), the only units in which the paper's ``eta = 0.1, alpha = 0.9`` (section 5)
converge (``docs/network.md``, finding b).
"""

from __future__ import annotations

from torch import Tensor

from hintik.robot.network._batched import _bvec

# The paper's settings (section 5), taken where NetworkConfig leaves a field None.
PAPER_DEFAULTS: dict[str, float | int | str] = {
    "eta": 0.1,
    "alpha": 0.9,
    "max_iters": 2000,
    "angle_unit": "deg",
}


def paper_delta_3(J: Tensor, dp: Tensor, Z3: Tensor) -> Tensor:
    """The output delta ``delta_3 = J^T e``, ``e = dp - J Z3`` (eqs. 30, 35): (B, n).

    Args:
        J: (B, m, n) [m/unit]; dp: (B, m) [m]; Z3: (B, n) [unit] the network's output.
    """
    return _bvec(J.mT, dp - _bvec(J, Z3))


def paper_stopped(error: Tensor, tol: float) -> Tensor:
    """The paper's stopping test ``|dp - J Z3| <= tol``: error (B,) [m] -> (B,) bool."""
    return error <= tol

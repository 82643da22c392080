"""The hint-input back-propagation network of section 4.2, batched per episode.

One :class:`HintNetwork` holds B independent networks, one per episode, as batched
weight tensors (eqs. 25-29, biases in the first row)::

    U: (B, 1+m+n, l1)    V: (B, 1+l1, l2)    W: (B, 1+l2, n)

The input is ``X = [1, dp, dtheta_h]`` (eq. 22), the hidden layers are tanh
(eqs. 22-23) and the output ``Z3 = W^T Z2`` is **linear**: eq. (24) prints sigma on
the output, but eq. (32) (the cost the update is derived from) assumes a linear
output, and a joint step is unbounded, so the output is linear here.

At every control step :meth:`HintNetwork.solve` trains the networks online,
warm-started from the weights left by the previous control step (the weights are
the controller's state), until each episode's stopping test holds or
``max_iters`` is reached. Episodes that have stopped are masked: they stay in the
batch and stop changing. Two variants (see ``docs/network.md``):

``"paper"``
    The paper as written: ``e = dp - J Z3`` (eq. 30), ``delta_3 = J^T e`` (eq. 35),
    eqs. (36)-(40) with momentum (eq. 33). Angles inside the network are in degrees
    by default (input ``dtheta_h``, output ``Z3``, ``J`` in m/deg), the only units in
    which ``eta = 0.1, alpha = 0.9`` converge. Its null-space motion is never trained.

``"hint"`` (default)
    Trains ``Z3`` toward ``dtheta* = J# dp + (I - J# J) dtheta_h`` (eq. 7 with
    ``y = dtheta_h``, ``J#`` a damped pseudoinverse) with a normalised
    (affine-projection, Gauss-Newton in output space) step: ``delta_3 = (K + mu I)^-1 r``,
    ``r = dtheta* - Z3``, ``K`` the network's tangent kernel, then ordinary
    back-propagation, eqs. (36)-(40). Converges in a few iterations per control step.

The package, by concern (each module imports only those above it)::

    _batched.py  the batched products used below
    paper.py     the paper's variant: its defaults, delta_3 (eqs. 30, 35), stopping test
    config.py    NetworkConfig and the variants' defaults
    model.py     NetworkModel: the weights, their state, the forward pass (eqs. 22-29)
    update.py    OnlineNetwork: one online iteration: the problem of eq. (7), the tangent
                 kernel, back-propagation (eqs. 35-40) and the step of eq. (33)
    solve.py     HintNetwork: a control step's training loop (solve) and its result

All user-facing angles are radians; Jacobians are m/rad; lengths are metres.
"""

from __future__ import annotations

from hintik.robot.network.config import AngleUnit, NetworkConfig, Variant
from hintik.robot.network.model import Layers
from hintik.robot.network.solve import HintNetwork, NetworkStep
from hintik.robot.network.update import WeightStep

__all__ = [
    "Variant",
    "AngleUnit",
    "NetworkConfig",
    "NetworkStep",
    "Layers",
    "WeightStep",
    "HintNetwork",
]

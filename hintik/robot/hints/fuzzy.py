"""The fuzzy hint generators of section 4.1, wired to the planner's path.

For every link inside the space the generator finds the segment the link meets
and feeds the chained models (1) -> (2), (3), ... (:mod:`hintik.robot.fuzzy`):

* the end link n (Table 2): the segment the end-effector tracks, its phi_i and
  the end-effector's x'; its output is measured from the direction of the
  segment before (phi_i is the turn from it), the first segment for i = 1;
* every other inside link j (Table 3): the segment on which joint j+1 (the
  link's tip) projects, that segment's phi_i, x' = the tip's fractional position
  along it, and the side of the tip (above = left of the segment direction); its
  output is measured from that segment's direction.

The output angle plus the reference direction is the link's absolute angle;
links outside keep theirs (the paper's "previous values").

``fuzzy-paper`` uses the paper's rules and hard switches; ``fuzzy-tuned`` loads
parameters fitted by gradient (``benchmarks/tune_fuzzy.py``) from
``hintik/data/fuzzy/tuned.json``.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import torch

from hintik.errors import ConfigError
from hintik.robot.fuzzy import HintFuzzySystem, paper_defaults
from hintik.robot.hints.base import HintContext, HintGenerator, register_hint

__all__ = ["FuzzyHintGenerator", "FuzzyPaper", "FuzzyTuned", "fuzzy_inputs", "tuned_path"]


def tuned_path() -> Path:
    """The bundled tuned parameter file."""
    return Path(str(resources.files("hintik"))) / "data" / "fuzzy" / "tuned.json"


def _heading(d: torch.Tensor) -> torch.Tensor:
    return torch.atan2(d[..., 1], d[..., 0])


def fuzzy_inputs(ctx: HintContext) -> dict[str, torch.Tensor]:
    """The per-link inputs of the fuzzy system and each link's reference direction.

    Returns a dict of ``(B, n)`` tensors: ``phi`` [rad], ``x``, ``side`` [m], ``ref`` [rad]
    (absolute direction the output is measured from) and ``is_end`` (bool).
    """
    path = ctx.path
    B, n = ctx.theta.shape
    dev = ctx.theta.device
    ar = torch.arange(B, device=dev)
    pr = ctx.tip_projection()  # tips of the links (end link: the end-effector)
    k = pr.seg
    L = path.lengths.gather(1, k).clamp_min(1e-12)
    phi = path.phi.gather(1, k)
    x = (pr.t / L).clamp(0.0, 1.0)
    ref = _heading(path.dirs.gather(1, k[..., None].expand(B, n, 3)))
    # the end link follows the end-effector's own segment, measured from the one before
    i = path.seg
    prev = (i - 1).clamp_min(0)
    phi = phi.clone()
    x = x.clone()
    ref = ref.clone()
    phi[:, -1] = path.phi[ar, i]
    x[:, -1] = path.x_prime
    ref[:, -1] = _heading(path.dirs[ar, prev])
    is_end = torch.zeros(B, n, dtype=torch.bool, device=dev)
    is_end[:, -1] = True
    return {"phi": phi, "x": x, "side": pr.side, "ref": ref, "is_end": is_end}


class FuzzyHintGenerator(HintGenerator):
    """A fuzzy hint generator with the parameters of a :class:`HintFuzzySystem` dict."""

    arms = "planar"
    arms_note = ("its rules are angles in the plane; use the 'path' hint, its 3-D form for "
                 "any serial chain")

    def __init__(self, params: dict[str, Any]) -> None:
        self.system = HintFuzzySystem.from_dict(params, trainable=False)

    def link_targets(self, ctx: HintContext) -> torch.Tensor:
        inp = fuzzy_inputs(ctx)
        sysm = self.system.to(ctx.theta.dtype)
        out = sysm(inp["phi"], ctx.psi_max, inp["x"], inp["side"], inp["is_end"], inside=ctx.inside)
        return inp["ref"] + out.theta


@register_hint
class FuzzyPaper(FuzzyHintGenerator):
    """The paper's fuzzy models as printed (Tables 1-3, hard switches)."""

    name = "fuzzy-paper"

    def __init__(self) -> None:
        super().__init__(paper_defaults())


@register_hint
class FuzzyTuned(FuzzyHintGenerator):
    """The fuzzy models with parameters fitted by gradient (smooth switches).

    Args:
        params: a parameter file (default: the bundled ``tuned.json``).
    """

    name = "fuzzy-tuned"

    def __init__(self, params: str | Path | None = None) -> None:
        p = Path(params) if params is not None else tuned_path()
        try:
            data = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{p}: cannot load fuzzy parameters ({exc})") from None
        super().__init__(data)

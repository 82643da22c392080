"""The paper's fuzzy hint generator: fuzzy model (1) and fuzzy models (2), (3), ... (section 4.1).

* :class:`ConeAngleModel` -- fuzzy model (1), Table 1, eqs. (10)-(11): the turn angle
  ``phi_i`` -> the cone angles ``psi_j`` within ``[0, psi_j,max]``.
* :class:`LinkHintModel` -- fuzzy models (2), (3), ..., Tables 2 and 3, eqs. (12)-(21):
  ``(phi_i, psi_j)`` -> the hint ``theta_hj``. ``role="end"`` is Table 2 (link n),
  ``role="inner"`` is Table 3 (every other link inside the enclosed space).
* :class:`HintFuzzySystem` -- the three wired together over (B, J) links, with JSON-able
  :meth:`~HintFuzzySystem.to_dict` / :meth:`~HintFuzzySystem.from_dict` and
  :func:`paper_defaults`.

Angles are radians at the API; the dict/JSON form holds the paper's degrees. ``theta_hj``
is read as the signed angle [rad, counter-clockwise positive] of link j measured from the
direction of a *reference segment* of the planned path: for the end link the segment before
the one the end-effector tracks (``phi_i`` is the turn from it), for an inner link the segment
that link meets. It is not a relative joint angle; see ``docs/fuzzy.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal, NamedTuple

import torch
from torch import Tensor, nn

from hintik.errors import ConfigError
from hintik.robot.fuzzy.layers import Floats, FunctionSugeno, GaussianMF, _floating, _vector

__all__ = [
    "PHI_LABELS",
    "PSI_LABELS",
    "TABLE1",
    "TABLE2_ANTECEDENTS",
    "TABLE2_FIRST",
    "TABLE2_SECOND",
    "TABLE3_ANTECEDENTS",
    "TABLE3_ABOVE",
    "TABLE3_UNDER",
    "DEFAULT_PHI_CENTERS_DEG",
    "DEFAULT_PHI_SIGMAS_DEG",
    "DEFAULT_FRACTIONS",
    "DEFAULT_PSI_SIGMAS_FRAC",
    "f1",
    "f1_prime",
    "f2",
    "f2_prime",
    "f3",
    "f3_prime",
    "ConeAngleModel",
    "LinkHintModel",
    "FuzzyHint",
    "HintFuzzySystem",
    "paper_defaults",
]

FORMAT_NAME = "hintik.fuzzy"  # the file format's name (not a module path)
FORMAT_VERSION = 1

#: Linguistic labels of the seven sets of ``phi_i`` (universe [-120, 120] deg), in order.
PHI_LABELS: tuple[str, ...] = ("NB", "NM", "NS", "ZE", "PS", "PM", "PB")
#: Labels of the three sets of ``psi_j`` (universe [0, psi_j,max]) and of model (1)'s
#: consequents, in order.
PSI_LABELS: tuple[str, ...] = ("PS", "PM", "PB")

#: Table 1, fuzzy model (1): rule k -> (label of phi_i, label of every psi_j).
TABLE1: tuple[tuple[str, str], ...] = (
    ("PS", "PS"),
    ("NS", "PS"),
    ("PM", "PM"),
    ("NM", "PM"),
    ("PB", "PB"),
    ("NB", "PB"),
    ("ZE", "PS"),
)
#: Table 2 (end link), antecedents: rule k -> (label of phi_i, label of psi_n). Rule 5's
#: "psi_3 is NM" of the first block is read as PM, as in the second block (docs/fuzzy.md).
TABLE2_ANTECEDENTS: tuple[tuple[str, str], ...] = (
    ("ZE", "PS"),
    ("PS", "PS"),
    ("NS", "PS"),
    ("PM", "PM"),
    ("NM", "PM"),
    ("PB", "PB"),
    ("NB", "PB"),
)
#: Table 2 consequents for ``0 < x' <= 1/2`` and for ``1/2 < x' <= 1`` (eqs. 16-19).
TABLE2_FIRST: tuple[str, ...] = ("-psi", "f1", "f2", "f1", "f2", "f1", "f2")
TABLE2_SECOND: tuple[str, ...] = ("-psi", "f1'", "f2'", "f1'", "f2'", "f1'", "f2'")
#: Table 3 (inner links), antecedents: rule k -> (label of phi_i, label of psi_j).
TABLE3_ANTECEDENTS: tuple[tuple[str, str], ...] = TABLE2_ANTECEDENTS
#: Table 3 consequents when joint j+1 is above / under the planned trajectory (eqs. 20-21).
TABLE3_ABOVE: tuple[str, ...] = ("psi", "f3", "psi", "f3", "psi", "f3", "psi")
TABLE3_UNDER: tuple[str, ...] = ("psi", "f3'", "-psi", "f3'", "-psi", "f3'", "-psi")

#: Default centres of the phi sets: evenly spaced over the paper's universe [-120, 120] deg.
DEFAULT_PHI_CENTERS_DEG: tuple[float, ...] = (-120.0, -80.0, -40.0, 0.0, 40.0, 80.0, 120.0)
#: Default widths: neighbours (40 deg apart) cross at membership 1/2, sigma = 20/sqrt(ln 2).
DEFAULT_PHI_SIGMAS_DEG: tuple[float, ...] = (20.0 / math.sqrt(math.log(2.0)),) * 7
#: Default consequents of model (1) (Table 1) as fractions of psi_j,max: PS, PM, PB.
DEFAULT_FRACTIONS: tuple[float, float, float] = (0.25, 0.5, 0.75)
#: Default widths of the psi sets in fractions of psi_j,max: neighbours cross at 1/2.
DEFAULT_PSI_SIGMAS_FRAC: tuple[float, ...] = (0.125 / math.sqrt(math.log(2.0)),) * 3

_PSI_MAX_FLOOR = 1e-12  # [rad] guards psi / psi_max against a zero psi_max


def _phi_index(label: str) -> int:
    return PHI_LABELS.index(label)


def _psi_index(label: str) -> int:
    return PSI_LABELS.index(label)


# ----------------------------------------------------------------------------------------
# Consequent functions, eqs. (16)-(21). Inputs broadcast; all angles [rad], x' in [0, 1].
# ----------------------------------------------------------------------------------------


def f1(phi: Tensor, psi: Tensor, x: Tensor) -> Tensor:
    """Eq. (16): ``phi sin(pi x') - psi`` [rad]."""
    return phi * torch.sin(torch.pi * x) - psi


def f1_prime(phi: Tensor, psi: Tensor, x: Tensor) -> Tensor:
    """Eq. (17): ``phi - psi cos(pi (2 x' - 1))`` [rad]."""
    return phi - psi * torch.cos(torch.pi * (2.0 * x - 1.0))


def f2(phi: Tensor, psi: Tensor, x: Tensor) -> Tensor:
    """Eq. (18): ``phi tan(pi x' / 2) - psi cos(2 pi x')`` [rad]; pole at x' = 1."""
    return phi * torch.tan(0.5 * torch.pi * x) - psi * torch.cos(2.0 * torch.pi * x)


def f2_prime(phi: Tensor, psi: Tensor, x: Tensor) -> Tensor:
    """Eq. (19): ``phi + psi cos(pi (2 x' - 1))`` [rad]."""
    return phi + psi * torch.cos(torch.pi * (2.0 * x - 1.0))


def f3(psi: Tensor, x: Tensor) -> Tensor:
    """Eq. (20): ``psi cos(3 pi x' / 2)`` [rad]."""
    return psi * torch.cos(1.5 * torch.pi * x)


def f3_prime(psi: Tensor, x: Tensor) -> Tensor:
    """Eq. (21): ``-psi sin(pi x' / 2)`` [rad]."""
    return -psi * torch.sin(0.5 * torch.pi * x)


def _switch(s: Tensor, width: float) -> Tensor:
    """Weight in [0, 1] of the block selected by ``s > 0``.

    ``width == 0``: the paper's hard switch, ``1`` where ``s > 0`` else ``0``.
    ``width > 0``: a C2 quintic smoothstep rising over ``[-width, width]``; exactly 0
    below and 1 above the band, so the output equals the paper's formula outside it.
    """
    if width == 0.0:
        return (s > 0).to(s.dtype)
    t = ((s + width) / (2.0 * width)).clamp(0.0, 1.0)
    return t * t * t * (t * (6.0 * t - 15.0) + 10.0)


def _logit(p: Tensor) -> Tensor:
    return torch.log(p) - torch.log1p(-p)


def _deg(values: Floats) -> Tensor:
    return _vector(values, "angles") * (math.pi / 180.0)


# ----------------------------------------------------------------------------------------
# dict helpers
# ----------------------------------------------------------------------------------------


def _check_keys(d: Any, required: Sequence[str], where: str) -> Mapping[str, Any]:
    if not isinstance(d, Mapping):
        raise ConfigError(f"{where}: expected an object, got {type(d).__name__}")
    unknown = sorted(set(d) - set(required))
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {unknown}; valid fields: {list(required)}")
    missing = [k for k in required if k not in d]
    if missing:
        raise ConfigError(f"{where}: missing field(s) {missing}")
    return d


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    return float(value)


def _numbers(value: Any, n: int, where: str) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ConfigError(f"{where}: expected a list of {n} numbers, got {value!r}")
    return [_number(v, where) for v in value]


def _sets_to_dict(mf: GaussianMF, labels: Sequence[str], scale: float, unit: str) -> dict:
    return {
        "labels": list(labels),
        f"centers_{unit}": [v * scale for v in mf.centers.detach().cpu().tolist()],
        f"sigmas_{unit}": [v * scale for v in mf.sigmas.detach().cpu().tolist()],
    }


def _sets_from_dict(
    d: Any, labels: Sequence[str], scale: float, unit: str, where: str
) -> tuple[list[float], list[float]]:
    d = _check_keys(d, ["labels", f"centers_{unit}", f"sigmas_{unit}"], where)
    if list(d["labels"]) != list(labels):
        raise ConfigError(f"{where}.labels: expected {list(labels)}, got {d['labels']!r}")
    n = len(labels)
    centers = [v * scale for v in _numbers(d[f"centers_{unit}"], n, f"{where}.centers_{unit}")]
    sigmas = [v * scale for v in _numbers(d[f"sigmas_{unit}"], n, f"{where}.sigmas_{unit}")]
    return centers, sigmas


# ----------------------------------------------------------------------------------------
# Fuzzy model (1)
# ----------------------------------------------------------------------------------------


class ConeAngleModel(nn.Module):
    """Fuzzy model (1): zero-order Sugeno model of Table 1, eqs. (10)-(11).

    ``psi_j = psi_j,max * sum_k h_k C_k / sum_k h_k`` with ``h_k = mu_k(phi_i)`` (eq. 10)
    and ``C_k`` the fraction of rule k's consequent label (PS, PM or PB). Because every
    ``psi_j`` takes the same label in a rule (Table 1), the consequent constants of eq. (11)
    are ``C_jk = fraction(label_k) * psi_j,max`` and one set of fractions serves all links.

    Args:
        phi_centers: (7,) centres of NB..PB [rad]; default -120..120 deg step 40 deg.
        phi_sigmas: (7,) widths [rad] > 0; default 20/sqrt(ln 2) deg (neighbours cross at 1/2).
        fractions: (3,) consequents PS, PM, PB as fractions of psi_j,max, each in (0, 1);
            default (0.25, 0.5, 0.75). Held as logits so psi stays inside (0, psi_max).
        trainable: whether the parameters receive gradients.
    """

    consequent_index: Tensor

    def __init__(
        self,
        phi_centers: Floats | None = None,
        phi_sigmas: Floats | None = None,
        fractions: Floats | None = None,
        *,
        trainable: bool = True,
    ) -> None:
        super().__init__()
        centers = _deg(DEFAULT_PHI_CENTERS_DEG) if phi_centers is None else phi_centers
        sigmas = _deg(DEFAULT_PHI_SIGMAS_DEG) if phi_sigmas is None else phi_sigmas
        mf = GaussianMF(
            _vector(centers, "phi_centers", length=7),
            _vector(sigmas, "phi_sigmas", positive=True, length=7),
            trainable=trainable,
        )
        self.sugeno = FunctionSugeno([mf], [[_phi_index(a)] for a, _ in TABLE1])
        frac = _vector(DEFAULT_FRACTIONS if fractions is None else fractions, "fractions", length=3)
        if not bool(((frac > 0) & (frac < 1)).all()):
            raise ConfigError(f"fractions must lie in (0, 1), got {frac.tolist()}")
        self.fraction_logits = nn.Parameter(_logit(frac), requires_grad=trainable)
        self.register_buffer(
            "consequent_index",
            torch.tensor([_psi_index(c) for _, c in TABLE1], dtype=torch.long),
            persistent=False,
        )

    @property
    def phi_sets(self) -> GaussianMF:
        """The seven Gaussian sets NB..PB of ``phi_i`` [rad]."""
        mf = self.sugeno.rules.mfs[0]
        assert isinstance(mf, GaussianMF)
        return mf

    @property
    def fractions(self) -> Tensor:
        """(3,) consequents PS, PM, PB as fractions of psi_j,max (float64, differentiable)."""
        return torch.sigmoid(self.fraction_logits)

    def fraction(self, phi: Tensor) -> Tensor:
        """Eq. (11) before scaling: ``phi: (B, ...) [rad]`` -> ``psi / psi_max: (B, ...)``."""
        phi = _floating(phi)
        z = self.fractions.to(dtype=phi.dtype, device=phi.device)
        z = z.index_select(0, self.consequent_index.to(phi.device))
        return self.sugeno(phi, z=z)

    def forward(self, phi: Tensor, psi_max: Tensor) -> Tensor:
        """Cone angles of model (1).

        Args:
            phi: (B,) one turn angle for all links, or (B, J) one per link [rad], signed.
            psi_max: (B, J) permissible limits psi_j,max of eq. (3) [rad].

        Returns:
            psi: (B, J) cone angles [rad], each in (0, psi_j,max).
        """
        if psi_max.ndim != 2:
            raise ValueError(f"psi_max must have shape (B, J), got {tuple(psi_max.shape)}")
        if phi.ndim == 1:
            phi = phi.unsqueeze(-1)
        elif phi.ndim != 2:
            raise ValueError(f"phi must have shape (B,) or (B, J), got {tuple(phi.shape)}")
        if phi.shape[0] != psi_max.shape[0]:
            raise ValueError(f"batch sizes differ: phi {phi.shape[0]}, psi_max {psi_max.shape[0]}")
        frac = self.fraction(phi)
        return frac * psi_max.to(dtype=frac.dtype)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able parameters, angles in degrees."""
        return {
            "phi_sets": _sets_to_dict(self.phi_sets, PHI_LABELS, 180.0 / math.pi, "deg"),
            "fractions": dict(zip(PSI_LABELS, self.fractions.detach().cpu().tolist(), strict=True)),
        }

    @classmethod
    def from_dict(
        cls, d: Mapping[str, Any], *, trainable: bool = True, where: str = "cone"
    ) -> ConeAngleModel:
        """Inverse of :meth:`to_dict`; raises :class:`ConfigError` naming the bad field."""
        d = _check_keys(d, ["phi_sets", "fractions"], where)
        centers, sigmas = _sets_from_dict(
            d["phi_sets"], PHI_LABELS, math.pi / 180.0, "deg", f"{where}.phi_sets"
        )
        fr = _check_keys(d["fractions"], PSI_LABELS, f"{where}.fractions")
        fractions = [_number(fr[k], f"{where}.fractions.{k}") for k in PSI_LABELS]
        return cls(centers, sigmas, fractions, trainable=trainable)


# ----------------------------------------------------------------------------------------
# Fuzzy models (2), (3), ...
# ----------------------------------------------------------------------------------------


class LinkHintModel(nn.Module):
    """Fuzzy model (2) (Table 2, ``role="end"``) or (3), (4), ... (Table 3, ``role="inner"``).

    Sugeno model with two inputs, eqs. (12)-(14): seven sets on ``phi_i`` and three on
    ``psi_j``; the psi sets live on ``u = psi_j / psi_j,max`` so one model serves links with
    different limits. Firing strength ``h_k = mu_k1(phi_i) mu_k2(u)`` (eq. 13), output the
    weighted average of the rule functions (eq. 14):

    * ``role="end"`` (Table 2): rule 1 ``-psi``; rules 2, 4, 6 ``f1`` / ``f1'``; rules
      3, 5, 7 ``f2`` / ``f2'`` (eqs. 16-19) for ``x' <= 1/2`` / ``x' > 1/2``.
    * ``role="inner"`` (Table 3): rule 1 ``+psi``; rules 2, 4, 6 ``f3`` / ``f3'``
      (eqs. 20-21); rules 3, 5, 7 ``+psi`` / ``-psi`` for joint j+1 above / under the path.

    Args:
        role: ``"end"`` or ``"inner"``.
        phi_centers, phi_sigmas: (7,) sets NB..PB of phi [rad]; defaults as model (1).
        psi_centers: (3,) centres of PS, PM, PB as fractions of psi_j,max; default
            (0.25, 0.5, 0.75), model (1)'s default consequents, so model (1)'s output
            fires its own label fully.
        psi_sigmas: (3,) widths as fractions of psi_j,max; default 0.125/sqrt(ln 2).
        switch_width: half-width of the x' switch band (dimensionless, in [0, 1/2)); 0 is
            the paper's hard switch at x' = 1/2, > 0 a C2 smoothstep over
            ``[1/2 - w, 1/2 + w]``.
        side_switch_width: half-width [m] (>= 0) of the above/under switch band around
            ``side = 0``; 0 is the paper's hard switch.
        trainable: whether the sets receive gradients.
    """

    block_a: Tensor
    block_b: Tensor

    def __init__(
        self,
        role: Literal["end", "inner"] = "end",
        phi_centers: Floats | None = None,
        phi_sigmas: Floats | None = None,
        psi_centers: Floats | None = None,
        psi_sigmas: Floats | None = None,
        *,
        switch_width: float = 0.0,
        side_switch_width: float = 0.0,
        trainable: bool = True,
    ) -> None:
        super().__init__()
        if role not in ("end", "inner"):
            raise ConfigError(f"unknown link model role {role!r}; choose one of: end, inner")
        self.role = role
        if not (isinstance(switch_width, (int, float)) and 0.0 <= switch_width < 0.5):
            raise ConfigError(f"switch_width must be in [0, 0.5), got {switch_width!r}")
        if not (
            isinstance(side_switch_width, (int, float))
            and math.isfinite(side_switch_width)
            and side_switch_width >= 0.0
        ):
            raise ConfigError(f"side_switch_width must be >= 0 [m], got {side_switch_width!r}")
        self.switch_width = float(switch_width)
        self.side_switch_width = float(side_switch_width)
        phi_mf = GaussianMF(
            _vector(
                _deg(DEFAULT_PHI_CENTERS_DEG) if phi_centers is None else phi_centers,
                "phi_centers",
                length=7,
            ),
            _vector(
                _deg(DEFAULT_PHI_SIGMAS_DEG) if phi_sigmas is None else phi_sigmas,
                "phi_sigmas",
                positive=True,
                length=7,
            ),
            trainable=trainable,
        )
        psi_mf = GaussianMF(
            _vector(
                DEFAULT_FRACTIONS if psi_centers is None else psi_centers, "psi_centers", length=3
            ),
            _vector(
                DEFAULT_PSI_SIGMAS_FRAC if psi_sigmas is None else psi_sigmas,
                "psi_sigmas",
                positive=True,
                length=3,
            ),
            trainable=trainable,
        )
        table = TABLE2_ANTECEDENTS if role == "end" else TABLE3_ANTECEDENTS
        self.sugeno = FunctionSugeno(
            [phi_mf, psi_mf], [[_phi_index(a), _psi_index(b)] for a, b in table]
        )
        # Rule k's consequent as an index into the stacked candidate functions.
        cand: tuple[str, ...]
        if role == "end":
            cand = ("-psi", "f1", "f2", "f1'", "f2'")
            first, second = TABLE2_FIRST, TABLE2_SECOND
        else:
            cand = ("psi", "f3", "f3'", "-psi")
            first, second = TABLE3_UNDER, TABLE3_ABOVE
        # block_a: selected when the switch weight is 0 (x' <= 1/2, or joint under the path);
        # block_b: selected when it is 1 (x' > 1/2, or joint above the path).
        self.register_buffer(
            "block_a", torch.tensor([cand.index(c) for c in first]), persistent=False
        )
        self.register_buffer(
            "block_b", torch.tensor([cand.index(c) for c in second]), persistent=False
        )

    @property
    def phi_sets(self) -> GaussianMF:
        """The seven Gaussian sets NB..PB of ``phi_i`` [rad]."""
        mf = self.sugeno.rules.mfs[0]
        assert isinstance(mf, GaussianMF)
        return mf

    @property
    def psi_sets(self) -> GaussianMF:
        """The three Gaussian sets PS, PM, PB of ``psi_j / psi_j,max`` (dimensionless)."""
        mf = self.sugeno.rules.mfs[1]
        assert isinstance(mf, GaussianMF)
        return mf

    def consequents(
        self, phi: Tensor, psi: Tensor, x: Tensor, side: Tensor | None = None
    ) -> Tensor:
        """Rule outputs ``z_k`` of Table 2 or 3, eqs. (15)-(21): (B, J) -> (B, J, 7) [rad]."""
        if self.role == "end":
            w = _switch(x - 0.5, self.switch_width)
            # The first block is only ever weighted for x' <= 1/2 + w < 1: evaluate it there,
            # away from f2's pole at x' = 1 (no inf * 0 = NaN, finite gradients).
            xa = x.clamp(max=0.5 + self.switch_width)
            cand = torch.stack(
                [
                    -psi,
                    f1(phi, psi, xa),
                    f2(phi, psi, xa),
                    f1_prime(phi, psi, x),
                    f2_prime(phi, psi, x),
                ],
                dim=-1,
            )
        else:
            if side is None:
                raise ValueError("the inner-link model (Table 3) needs side (B, J) [m]")
            w = _switch(side.to(dtype=x.dtype), self.side_switch_width)
            cand = torch.stack([psi, f3(psi, x), f3_prime(psi, x), -psi], dim=-1)
        za = cand.index_select(-1, self.block_a.to(cand.device))
        zb = cand.index_select(-1, self.block_b.to(cand.device))
        return za + w.unsqueeze(-1) * (zb - za)

    def forward(
        self,
        phi: Tensor,
        psi: Tensor,
        psi_max: Tensor,
        x: Tensor,
        side: Tensor | None = None,
    ) -> Tensor:
        """Hint angle ``theta_hj`` of eq. (14).

        Args:
            phi: (B, J) signed turn angle ``phi_i`` of the segment link j refers to [rad].
            psi: (B, J) cone angle ``psi_j`` from model (1) [rad].
            psi_max: (B, J) limit ``psi_j,max`` [rad] > 0 (floored at 1e-12).
            x: (B, J) ``x'`` in [0, 1]: for the end link the end-effector's fractional
                position along the tracked segment, for an inner link that of joint j+1
                along the segment link j meets.
            side: (B, J) [m] signed distance of joint j+1 from that segment, > 0 above
                (left of the segment direction); needed for ``role="inner"`` only.

        Returns:
            theta: (B, J) [rad], signed angle of link j from its reference segment.
        """
        phi = _floating(phi)
        dtype = phi.dtype
        psi, psi_max, x = (t.to(dtype=dtype) for t in (psi, psi_max, x))
        u = psi / psi_max.clamp(min=_PSI_MAX_FLOOR)
        z = self.consequents(phi, psi, x, side)
        return self.sugeno(phi, u, z=z)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able parameters and settings, angles in degrees."""
        return {
            "role": self.role,
            "phi_sets": _sets_to_dict(self.phi_sets, PHI_LABELS, 180.0 / math.pi, "deg"),
            "psi_sets": _sets_to_dict(self.psi_sets, PSI_LABELS, 1.0, "frac"),
            "switch_width": self.switch_width,
            "side_switch_width_m": self.side_switch_width,
        }

    @classmethod
    def from_dict(
        cls, d: Mapping[str, Any], *, trainable: bool = True, where: str = "link"
    ) -> LinkHintModel:
        """Inverse of :meth:`to_dict`; raises :class:`ConfigError` naming the bad field."""
        d = _check_keys(
            d, ["role", "phi_sets", "psi_sets", "switch_width", "side_switch_width_m"], where
        )
        if d["role"] not in ("end", "inner"):
            raise ConfigError(f"{where}.role: expected 'end' or 'inner', got {d['role']!r}")
        pc, ps = _sets_from_dict(
            d["phi_sets"], PHI_LABELS, math.pi / 180.0, "deg", f"{where}.phi_sets"
        )
        uc, us = _sets_from_dict(d["psi_sets"], PSI_LABELS, 1.0, "frac", f"{where}.psi_sets")
        return cls(
            d["role"],
            pc,
            ps,
            uc,
            us,
            switch_width=_number(d["switch_width"], f"{where}.switch_width"),
            side_switch_width=_number(d["side_switch_width_m"], f"{where}.side_switch_width_m"),
            trainable=trainable,
        )


# ----------------------------------------------------------------------------------------
# The whole hint generator
# ----------------------------------------------------------------------------------------


class FuzzyHint(NamedTuple):
    """Output of :class:`HintFuzzySystem`.

    Attributes:
        psi: (B, J) cone angles of model (1) [rad]; 0 where not ``inside``.
        theta: (B, J) hint angles theta_hj [rad] from each link's reference segment;
            0 where not ``inside``.
        inside: (B, J) bool, the links the fuzzy system produced a hint for.
    """

    psi: Tensor
    theta: Tensor
    inside: Tensor


class HintFuzzySystem(nn.Module):
    """Model (1) feeding one Table-2 model (end link) and one Table-3 model (inner links).

    Every inner link shares the same Table-3 model (the paper prints one, model (3), for
    n = 3, r = 1); each link uses its own ``phi_i``, ``psi_j``, ``x'`` and side.

    Args:
        cone: fuzzy model (1); default paper defaults.
        end: Table-2 model (``role="end"``); default paper defaults.
        inner: Table-3 model (``role="inner"``); default paper defaults.
    """

    def __init__(
        self,
        cone: ConeAngleModel | None = None,
        end: LinkHintModel | None = None,
        inner: LinkHintModel | None = None,
    ) -> None:
        super().__init__()
        end = LinkHintModel("end") if end is None else end
        inner = LinkHintModel("inner") if inner is None else inner
        if end.role != "end" or inner.role != "inner":
            raise ConfigError(
                f"end model must have role 'end' and inner model role 'inner', got "
                f"{end.role!r} and {inner.role!r}"
            )
        self.cone = ConeAngleModel() if cone is None else cone
        self.end = end
        self.inner = inner

    def forward(
        self,
        phi: Tensor,
        psi_max: Tensor,
        x: Tensor,
        side: Tensor,
        is_end: Tensor,
        inside: Tensor | None = None,
    ) -> FuzzyHint:
        """Hints for J links at once.

        Args:
            phi: (B, J) [rad] turn angle of the segment each link refers to.
            psi_max: (B, J) [rad] limits of eq. (3), > 0.
            x: (B, J) x' of each link (see :meth:`LinkHintModel.forward`).
            side: (B, J) [m] signed distance of joint j+1 from its segment (ignored for
                the end link).
            is_end: (J,) or (B, J) bool, True for the end link n (Table 2).
            inside: optional (B, J) bool, links inside the enclosed space; the others get
                0 and their inputs are ignored (even NaN), gradients included.

        Returns:
            :class:`FuzzyHint` with psi and theta (B, J) [rad].
        """
        phi = _floating(phi)
        dtype = phi.dtype
        psi_max, x, side = (t.to(dtype=dtype) for t in (psi_max, x, side))
        if inside is None:
            inside = torch.ones(phi.shape, dtype=torch.bool, device=phi.device)
        else:
            inside = inside.to(dtype=torch.bool).expand(phi.shape)
            zero = torch.zeros((), dtype=dtype, device=phi.device)
            phi = torch.where(inside, phi, zero)
            psi_max = torch.where(inside, psi_max, zero + 1.0)
            x = torch.where(inside, x, zero)
            side = torch.where(inside, side, zero)
        psi = self.cone(phi, psi_max)
        theta_end = self.end(phi, psi, psi_max, x)
        theta_inner = self.inner(phi, psi, psi_max, x, side)
        theta = torch.where(is_end.to(dtype=torch.bool, device=phi.device), theta_end, theta_inner)
        zero = torch.zeros((), dtype=theta.dtype, device=theta.device)
        return FuzzyHint(
            psi=torch.where(inside, psi, zero),
            theta=torch.where(inside, theta, zero),
            inside=inside,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-able parameters of the three models, angles in degrees."""
        return {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "cone": self.cone.to_dict(),
            "end": self.end.to_dict(),
            "inner": self.inner.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, trainable: bool = True) -> HintFuzzySystem:
        """Inverse of :meth:`to_dict`; raises :class:`ConfigError` naming the bad field."""
        d = _check_keys(d, ["format", "version", "cone", "end", "inner"], "fuzzy")
        if d["format"] != FORMAT_NAME or d["version"] != FORMAT_VERSION:
            raise ConfigError(
                f"fuzzy: expected format {FORMAT_NAME!r} version {FORMAT_VERSION}, got "
                f"{d['format']!r} version {d['version']!r}"
            )
        end = LinkHintModel.from_dict(d["end"], trainable=trainable, where="end")
        inner = LinkHintModel.from_dict(d["inner"], trainable=trainable, where="inner")
        if end.role != "end" or inner.role != "inner":
            raise ConfigError("fuzzy: 'end' must have role 'end' and 'inner' role 'inner'")
        return cls(ConeAngleModel.from_dict(d["cone"], trainable=trainable), end, inner)


def paper_defaults(*, switch_width: float = 0.0, side_switch_width: float = 0.0) -> dict[str, Any]:
    """The paper variant as a JSON-able dict for :meth:`HintFuzzySystem.from_dict`.

    Sets: seven phi sets centred -120..120 deg step 40 deg, three psi sets centred on
    the consequent fractions (0.25, 0.5, 0.75) of psi_max, all crossing their neighbours
    at membership 1/2. Switches hard (width 0) unless given.
    """
    return HintFuzzySystem(
        ConeAngleModel(),
        LinkHintModel("end", switch_width=switch_width, side_switch_width=side_switch_width),
        LinkHintModel("inner", switch_width=switch_width, side_switch_width=side_switch_width),
    ).to_dict()

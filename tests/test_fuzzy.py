"""Tests of hintik.robot.fuzzy against independent references.

The references here are written from the paper (section 4.1) and do not call the
code under test: the rule tables are re-typed from Tables 1-3 as label strings,
eqs. (10)-(14) are re-implemented as plain Python loops over the rules, and the
expected rule outputs are typed from eqs. (16)-(21).
"""

from __future__ import annotations

import json
import math

import pytest
import torch
from torch.autograd import gradcheck
from torch.func import functional_call

from hintik.errors import ConfigError
from hintik.robot.fuzzy import (
    ConeAngleModel,
    FunctionSugeno,
    GaussianMF,
    HintFuzzySystem,
    LinkHintModel,
    ProductTNorm,
    RuleBase,
    WeightedAverage,
    ZeroOrderSugeno,
    log_weighted_average,
    paper_defaults,
    weighted_average,
)

D = torch.float64
PI = math.pi
DEG = PI / 180.0

# ---- the paper's tables, re-typed ------------------------------------------------------
PHI_SETS = ["NB", "NM", "NS", "ZE", "PS", "PM", "PB"]
PHI_C_DEG = {"NB": -120, "NM": -80, "NS": -40, "ZE": 0, "PS": 40, "PM": 80, "PB": 120}
SIG_DEG = 20.0 / math.sqrt(math.log(2.0))  # crossing at 1/2 for 40 deg spacing
FRAC = {"PS": 0.25, "PM": 0.5, "PB": 0.75}
SIG_U = 0.125 / math.sqrt(math.log(2.0))

# Table 1: (phi label, psi label)
T1 = [("PS", "PS"), ("NS", "PS"), ("PM", "PM"), ("NM", "PM"), ("PB", "PB"), ("NB", "PB"),
      ("ZE", "PS")]  # fmt: skip
# Tables 2 and 3 antecedents (Table 2 rule 5 "psi is NM" read as PM)
T23 = [("ZE", "PS"), ("PS", "PS"), ("NS", "PS"), ("PM", "PM"), ("NM", "PM"), ("PB", "PB"),
       ("NB", "PB")]  # fmt: skip


def end_rule_value(k: int, phi: float, psi: float, x: float) -> float:
    """Consequent of Table 2 rule k (1-based), typed from eqs. (16)-(19)."""
    if k == 1:
        return -psi
    first = x <= 0.5
    if k in (2, 4, 6):
        if first:
            return phi * math.sin(PI * x) - psi  # f1, eq. (16)
        return phi - psi * math.cos(PI * (2 * x - 1))  # f1', eq. (17)
    if first:
        return phi * math.tan(PI / 2 * x) - psi * math.cos(2 * PI * x)  # f2, eq. (18)
    return phi + psi * math.cos(PI * (2 * x - 1))  # f2', eq. (19)


def inner_rule_value(k: int, psi: float, x: float, above: bool) -> float:
    """Consequent of Table 3 rule k (1-based), typed from eqs. (20)-(21)."""
    if k == 1:
        return psi
    if k in (2, 4, 6):
        if above:
            return psi * math.cos(1.5 * PI * x)  # f3, eq. (20)
        return -psi * math.sin(0.5 * PI * x)  # f3', eq. (21)
    return psi if above else -psi


def mu(q: float, c: float, s: float) -> float:
    """Eq. (10)."""
    return math.exp(-(((q - c) / s) ** 2))


def ref_cone_fraction(phi: float) -> float:
    """Eqs. (10)-(11) for Table 1 with the default sets, a plain loop."""
    phi_deg = phi / DEG
    num = den = 0.0
    for a, b in T1:
        h = mu(phi_deg, PHI_C_DEG[a], SIG_DEG)
        num += h * FRAC[b]
        den += h
    return num / den


def ref_link(role: str, phi: float, psi: float, psi_max: float, x: float, side: float) -> float:
    """Eqs. (12)-(14) for Table 2 or 3 with the default sets, a plain loop."""
    phi_deg, u = phi / DEG, psi / psi_max
    num = den = 0.0
    for k, (a, b) in enumerate(T23, start=1):
        h = mu(phi_deg, PHI_C_DEG[a], SIG_DEG) * mu(u, FRAC[b], SIG_U)  # eq. (13)
        if role == "end":
            z = end_rule_value(k, phi, psi, x)
        else:
            z = inner_rule_value(k, psi, x, side > 0)
        num += h * z
        den += h
    return num / den


def narrow_link(role: str) -> LinkHintModel:
    """Model whose sets are so narrow that only the rule at the input's centres fires."""
    return LinkHintModel(role, phi_sigmas=[1.0 * DEG] * 7, psi_sigmas=[0.01] * 3)


def check_params(module: torch.nn.Module, args: tuple, kwargs: dict | None = None) -> None:
    """gradcheck of module(*args) w.r.t. every trainable parameter, float64."""
    names = [n for n, p in module.named_parameters() if p.requires_grad]
    assert names, "module has no trainable parameters"
    params = [module.get_parameter(n).detach().clone().requires_grad_(True) for n in names]

    def f(*ps: torch.Tensor) -> torch.Tensor:
        out = functional_call(module, dict(zip(names, ps, strict=True)), args, kwargs or {})
        return out if isinstance(out, torch.Tensor) else out[1]

    assert gradcheck(f, params, eps=1e-6, atol=1e-5)


def rand(*shape: int, lo: float = -1.0, hi: float = 1.0, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return lo + (hi - lo) * torch.rand(*shape, generator=g, dtype=D)


# ---- layers ----------------------------------------------------------------------------


def test_gaussian_mf_matches_eq10_and_shapes() -> None:
    mf = GaussianMF([-1.0, 0.0, 2.0], [0.5, 1.0, 2.0])
    q = rand(6, 3, seed=1)
    out = mf(q)
    assert out.shape == (6, 3, 3)
    for idx in [(0, 0), (3, 2), (5, 1)]:
        for k, (c, s) in enumerate([(-1.0, 0.5), (0.0, 1.0), (2.0, 2.0)]):
            assert out[idx + (k,)].item() == pytest.approx(mu(q[idx].item(), c, s), rel=1e-12)
    assert torch.allclose(mf.sigmas, torch.tensor([0.5, 1.0, 2.0], dtype=D))
    assert torch.allclose(mf.centers, torch.tensor([-1.0, 0.0, 2.0], dtype=D))


def test_gaussian_mf_sigma_stays_positive_under_training() -> None:
    mf = GaussianMF([0.0], [0.1])
    opt = torch.optim.SGD(mf.parameters(), lr=10.0)
    for _ in range(5):
        opt.zero_grad()
        (-mf(torch.tensor([[3.0]], dtype=D)).sum()).backward()  # pushes sigma up
        opt.step()
        opt.zero_grad()
        mf(torch.tensor([[0.05]], dtype=D)).sum().backward()  # pushes sigma down
        opt.step()
    assert bool((mf.sigmas > 0).all())


@pytest.mark.parametrize(
    "centers,sigmas",
    [([0.0, 1.0], [1.0, 0.0]), ([0.0, 1.0], [1.0, -1.0]), ([0.0], [1.0, 2.0]),
     ([float("nan")], [1.0]), ([], [])],
)  # fmt: skip
def test_gaussian_mf_rejects_bad_parameters(centers: list, sigmas: list) -> None:
    with pytest.raises(ConfigError):
        GaussianMF(centers, sigmas)


def test_gaussian_mf_gradcheck() -> None:
    mf = GaussianMF([-1.0, 0.0, 2.0], [0.5, 1.0, 2.0])
    q = rand(3, 2, seed=2).requires_grad_(True)
    assert gradcheck(mf, (q,))
    check_params(mf, (q.detach(),))


def test_product_tnorm_eq13() -> None:
    table = [[0, 1], [2, 0], [1, 1], [2, 2]]
    tn = ProductTNorm(table, [3, 3])
    mu1, mu2 = rand(7, 3, lo=0, hi=1, seed=3), rand(7, 3, lo=0, hi=1, seed=4)
    h = tn(mu1, mu2)
    assert h.shape == (7, 4)
    for b in range(7):
        for k, (i, j) in enumerate(table):
            assert h[b, k].item() == pytest.approx(mu1[b, i].item() * mu2[b, j].item())
    log_h = tn.log_forward(mu1.log(), mu2.log())
    assert torch.allclose(log_h.exp(), h)
    assert gradcheck(tn, (mu1.requires_grad_(True), mu2.requires_grad_(True)))
    assert gradcheck(tn.log_forward, (mu1, mu2))


def test_product_tnorm_rejects_bad_table() -> None:
    with pytest.raises(ConfigError):
        ProductTNorm([[0, 3]], [3, 3])
    with pytest.raises(ConfigError):
        ProductTNorm([[0, -1]])
    with pytest.raises(ConfigError):
        ProductTNorm([0, 1])


def test_weighted_average_eq14_and_underflow() -> None:
    h, z = rand(6, 4, lo=0.1, hi=1, seed=5), rand(6, 4, seed=6)
    out = weighted_average(h, z)
    for b in range(6):
        ref = sum(h[b, k].item() * z[b, k].item() for k in range(4)) / h[b].sum().item()
        assert out[b].item() == pytest.approx(ref, rel=1e-12)
    assert torch.allclose(log_weighted_average(h.log(), z), out)
    assert torch.allclose(WeightedAverage()(h.log(), z), out)
    # every strength underflowed: plain version falls back to the mean, no NaN
    zero = torch.zeros(3, 4, dtype=D, requires_grad=True)
    zz = rand(3, 4, seed=7).requires_grad_(True)
    out0 = weighted_average(zero, zz)
    assert torch.allclose(out0, zz.mean(-1))
    out0.sum().backward()
    assert torch.isfinite(zero.grad).all() and torch.isfinite(zz.grad).all()
    # log version: strengths exp(-1e4), exp(-1e4 - 1): finite, and the limit of eq. (14)
    log_h = torch.tensor([[-1e4, -1e4 - 1.0, -2e4, -float("inf")]], dtype=D)
    zs = torch.tensor([[1.0, 2.0, 3.0, 4.0]], dtype=D)
    e = math.exp(-1.0)
    assert log_weighted_average(log_h, zs).item() == pytest.approx((1 + 2 * e) / (1 + e))
    all_inf = torch.full((1, 4), -float("inf"), dtype=D)
    assert torch.isfinite(log_weighted_average(all_inf, zs)).all()
    assert gradcheck(weighted_average, (h.requires_grad_(True), z.requires_grad_(True)))
    assert gradcheck(log_weighted_average, (h.log().detach().requires_grad_(True), z))


def two_input_reference(q1: float, q2: float, mfs: list, table: list, z: list) -> float:
    """Eqs. (12)-(14) with a plain loop; mfs = [(centres, sigmas)] per input."""
    num = den = 0.0
    for k, (i, j) in enumerate(table):
        h = mu(q1, mfs[0][0][i], mfs[0][1][i]) * mu(q2, mfs[1][0][j], mfs[1][1][j])
        num += h * z[k]
        den += h
    return num / den


MF1 = ([-1.0, 0.0, 1.0], [0.6, 0.7, 0.8])
MF2 = ([0.0, 1.0], [0.9, 0.5])
TABLE = [[0, 0], [1, 1], [2, 0], [2, 1]]


def test_zero_order_sugeno_matches_loop_and_gradcheck() -> None:
    cons = [[1.0, -2.0], [0.5, 3.0], [-1.0, 0.0], [2.0, 1.0]]
    model = ZeroOrderSugeno([GaussianMF(*MF1), GaussianMF(*MF2)], TABLE, cons)
    q1, q2 = rand(7, 3, seed=8), rand(7, 3, lo=0, hi=1, seed=9)
    out = model(q1, q2)
    assert out.shape == (7, 3, 2)
    for b, j in [(0, 0), (4, 2), (6, 1)]:
        for m in range(2):
            ref = two_input_reference(
                q1[b, j].item(), q2[b, j].item(), [MF1, MF2], TABLE, [c[m] for c in cons]
            )
            assert out[b, j, m].item() == pytest.approx(ref, rel=1e-12)
    single = ZeroOrderSugeno([GaussianMF(*MF1)], [[0], [1], [2]], [1.0, 2.0, 3.0])
    assert single(q1).shape == (7, 3)
    assert gradcheck(model, (q1[:3].requires_grad_(True), q2[:3].requires_grad_(True)))
    check_params(model, (q1[:3], q2[:3]))


def test_function_sugeno_matches_loop_and_gradcheck() -> None:
    model = FunctionSugeno([GaussianMF(*MF1), GaussianMF(*MF2)], TABLE)
    q1, q2, z = rand(6, 2, seed=10), rand(6, 2, lo=0, hi=1, seed=11), rand(6, 2, 4, seed=12)
    out = model(q1, q2, z=z)
    assert out.shape == (6, 2)
    for b, j in [(0, 1), (5, 0)]:
        ref = two_input_reference(q1[b, j].item(), q2[b, j].item(), [MF1, MF2], TABLE,
                                  z[b, j].tolist())  # fmt: skip
        assert out[b, j].item() == pytest.approx(ref, rel=1e-12)

    def f(a: torch.Tensor, b: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        return model(a, b, z=c)

    assert gradcheck(f, tuple(t[:3].clone().requires_grad_(True) for t in (q1, q2, z)))
    check_params(model, (q1[:3], q2[:3]), {"z": z[:3]})
    rb = RuleBase([GaussianMF(*MF1), GaussianMF(*MF2)], TABLE)
    assert rb(q1, q2).shape == (6, 2, 4)


def test_layers_no_nan_far_outside_and_float32() -> None:
    model = FunctionSugeno([GaussianMF(*MF1), GaussianMF(*MF2)], TABLE)
    q1 = torch.tensor([[1e6, -1e6, 1e30]], dtype=torch.float32, requires_grad=True)
    q2 = torch.tensor([[1e6, 0.0, -1e30]], dtype=torch.float32)
    z = torch.tensor([1.0, 2.0, 3.0, 4.0])
    out = model(q1, q2, z=z)
    assert out.dtype == torch.float32 and torch.isfinite(out).all()
    out.sum().backward()
    assert torch.isfinite(q1.grad).all()
    assert GaussianMF(*MF1)(q1.detach()).dtype == torch.float32


# ---- fuzzy model (1) -------------------------------------------------------------------


@pytest.mark.parametrize("rule", range(1, 8))
def test_table1_each_rule(rule: int) -> None:
    phi_label, psi_label = T1[rule - 1]
    model = ConeAngleModel(phi_sigmas=[1.0 * DEG] * 7)
    phi = torch.tensor([PHI_C_DEG[phi_label] * DEG], dtype=D)
    psi_max = torch.tensor([[0.4, 0.3]], dtype=D)
    psi = model(phi, psi_max)
    assert psi.shape == (1, 2)
    assert torch.allclose(psi, FRAC[psi_label] * psi_max, atol=1e-12, rtol=0)


def test_table1_rule7_zero_turn_gives_ps() -> None:
    model = ConeAngleModel(phi_sigmas=[1.0 * DEG] * 7)
    assert model.fraction(torch.zeros(1, dtype=D)).item() == pytest.approx(0.25, abs=1e-12)


def test_cone_model_full_average_matches_loop() -> None:
    model = ConeAngleModel()
    phi = rand(6, 3, lo=-150 * DEG, hi=150 * DEG, seed=13)
    psi_max = rand(6, 3, lo=0.2, hi=0.6, seed=14)
    psi = model(phi, psi_max)
    for b in range(6):
        for j in range(3):
            ref = ref_cone_fraction(phi[b, j].item()) * psi_max[b, j].item()
            assert psi[b, j].item() == pytest.approx(ref, rel=1e-12)
    assert bool(((psi > 0) & (psi < psi_max)).all())


def test_cone_model_defaults_cross_at_half() -> None:
    mf = ConeAngleModel().phi_sets
    for lo, hi in zip(PHI_SETS[:-1], PHI_SETS[1:], strict=True):
        mid = torch.tensor([(PHI_C_DEG[lo] + PHI_C_DEG[hi]) / 2 * DEG], dtype=D)
        m = mf(mid)[0]
        assert m[PHI_SETS.index(lo)].item() == pytest.approx(0.5)
        assert m[PHI_SETS.index(hi)].item() == pytest.approx(0.5)
    # the psi sets of models (2), (3) are centred on model (1)'s consequents
    link = LinkHintModel("end")
    u = ConeAngleModel().fractions
    assert torch.allclose(link.psi_sets(u).diagonal(), torch.ones(3, dtype=D))


def test_cone_model_gradcheck() -> None:
    model = ConeAngleModel()
    phi = rand(3, 2, lo=-2, hi=2, seed=15).requires_grad_(True)
    psi_max = rand(3, 2, lo=0.2, hi=0.6, seed=16).requires_grad_(True)
    assert gradcheck(model, (phi, psi_max))
    check_params(model, (phi.detach(), psi_max.detach()))


def test_cone_model_far_outside_goes_to_pb() -> None:
    model = ConeAngleModel()
    for dtype in (torch.float32, torch.float64):
        phi = torch.tensor([1e4, -1e4, 1000 * DEG], dtype=dtype, requires_grad=True)
        psi = model(phi, torch.ones(3, 1, dtype=dtype))
        assert psi.dtype == dtype
        assert torch.allclose(psi, torch.full((3, 1), 0.75, dtype=dtype))
        psi.sum().backward()
        assert torch.isfinite(phi.grad).all()


# ---- fuzzy models (2), (3) -------------------------------------------------------------


@pytest.mark.parametrize("rule", range(1, 8))
@pytest.mark.parametrize("x", [0.0, 0.2, 0.35, 0.5, 0.6, 0.9, 1.0])
def test_table2_each_rule_both_blocks(rule: int, x: float) -> None:
    phi_label, psi_label = T23[rule - 1]
    phi = PHI_C_DEG[phi_label] * DEG
    psi_max = 0.4
    psi = FRAC[psi_label] * psi_max
    t = lambda v: torch.tensor([[v]], dtype=D)  # noqa: E731
    out = narrow_link("end")(t(phi), t(psi), t(psi_max), t(x))
    assert out.item() == pytest.approx(end_rule_value(rule, phi, psi, x), abs=1e-12)


def test_table2_hand_numbers() -> None:
    """A few rule outputs written out as numbers (psi_max = 0.4 rad)."""
    t = lambda v: torch.tensor([[v]], dtype=D)  # noqa: E731
    m = narrow_link("end")
    # rule 2 (PS, PS), x' = 1/4: f1 = 40deg * sin(pi/4) - 0.1
    assert m(t(40 * DEG), t(0.1), t(0.4), t(0.25)).item() == pytest.approx(
        0.6981317007977318 * 0.7071067811865476 - 0.1
    )
    # rule 5 (NM, PM), x' = 1/4: f2 = -80deg * tan(pi/8) - 0.2 * cos(pi/2)
    assert m(t(-80 * DEG), t(0.2), t(0.4), t(0.25)).item() == pytest.approx(
        -1.3962634015954636 * 0.41421356237309503
    )
    # rule 6 (PB, PB), x' = 3/4: f1' = 120deg - 0.3 * cos(pi/2)
    assert m(t(120 * DEG), t(0.3), t(0.4), t(0.75)).item() == pytest.approx(2.0943951023931953)


@pytest.mark.parametrize("rule", range(1, 8))
@pytest.mark.parametrize("side", [0.2, 1e-9, 0.0, -0.2])
@pytest.mark.parametrize("x", [0.1, 0.5, 0.8])
def test_table3_each_rule_above_and_under(rule: int, side: float, x: float) -> None:
    phi_label, psi_label = T23[rule - 1]
    phi = PHI_C_DEG[phi_label] * DEG
    psi_max = 0.5
    psi = FRAC[psi_label] * psi_max
    t = lambda v: torch.tensor([[v]], dtype=D)  # noqa: E731
    out = narrow_link("inner")(t(phi), t(psi), t(psi_max), t(x), t(side))
    assert out.item() == pytest.approx(inner_rule_value(rule, psi, x, side > 0), abs=1e-12)


@pytest.mark.parametrize("role", ["end", "inner"])
def test_link_models_full_average_match_loop(role: str) -> None:
    model = LinkHintModel(role)
    B, J = 6, 3
    phi = rand(B, J, lo=-130 * DEG, hi=130 * DEG, seed=17)
    psi_max = rand(B, J, lo=0.2, hi=0.6, seed=18)
    psi = psi_max * rand(B, J, lo=0.1, hi=0.9, seed=19)
    x = rand(B, J, lo=0.0, hi=1.0, seed=20)
    side = rand(B, J, lo=-0.3, hi=0.3, seed=21)
    out = model(phi, psi, psi_max, x, side)
    assert out.shape == (B, J)
    for b in range(B):
        for j in range(J):
            ref = ref_link(role, *(v[b, j].item() for v in (phi, psi, psi_max, x, side)))
            assert out[b, j].item() == pytest.approx(ref, rel=1e-10, abs=1e-12)


def test_table2_x_switch_is_continuous_table3_side_switch_is_not() -> None:
    t = lambda v: torch.tensor([[v]], dtype=D)  # noqa: E731
    end = LinkHintModel("end")
    phi, psi, pm = t(0.9), t(0.2), t(0.4)
    below = end(phi, psi, pm, t(0.5))
    above = end(phi, psi, pm, t(0.5 + 1e-12))
    assert below.item() == pytest.approx(above.item(), abs=1e-9)  # f1(1/2)=f1'(1/2), f2 likewise
    inner = LinkHintModel("inner")
    up = inner(phi, psi, pm, t(0.3), t(1e-12))
    down = inner(phi, psi, pm, t(0.3), t(-1e-12))
    assert abs(up.item() - down.item()) > 0.05


def test_smooth_switches_exact_outside_band_and_differentiable() -> None:
    hard_e, soft_e = LinkHintModel("end"), LinkHintModel("end", switch_width=0.1)
    hard_i = LinkHintModel("inner")
    soft_i = LinkHintModel("inner", side_switch_width=0.05)
    phi = rand(7, 3, lo=-2, hi=2, seed=22)
    pm = rand(7, 3, lo=0.2, hi=0.6, seed=23)
    psi = pm * 0.5
    x = torch.tensor([0.0, 0.2, 0.39, 0.61, 0.8, 0.999, 1.0], dtype=D)[:, None].expand(7, 3)
    side = torch.tensor([-0.3, -0.06, 0.06, 0.3, -0.1, 0.1, 0.2], dtype=D)[:, None].expand(7, 3)
    assert torch.equal(hard_e(phi, psi, pm, x), soft_e(phi, psi, pm, x))
    assert torch.equal(hard_i(phi, psi, pm, x, side), soft_i(phi, psi, pm, x, side))
    # inside the bands: finite, continuous, gradcheck across the switch
    # (band edges included: the blend is C2, so there is no kink where it meets the paper)
    xs = torch.tensor([[0.4, 0.5, 0.6]], dtype=D, requires_grad=True)
    ss = torch.tensor([[-0.05, 0.01, 0.05]], dtype=D, requires_grad=True)
    args = (phi[:1], psi[:1], pm[:1])
    assert gradcheck(lambda xx: soft_e(*args, xx), (xs,))
    assert gradcheck(lambda s: soft_i(*args, xs.detach(), s), (ss,))
    # near x' = 1 (pole of f2's tan) a float32 model stays finite, gradients too
    x32 = torch.tensor([[0.99999, 1.0, 1.0]], dtype=torch.float32, requires_grad=True)
    out = soft_e(phi[:1].float(), psi[:1].float(), pm[:1].float(), x32)
    out.sum().backward()
    assert out.dtype == torch.float32 and torch.isfinite(out).all()
    assert torch.isfinite(x32.grad).all()


@pytest.mark.parametrize("role", ["end", "inner"])
def test_link_models_gradcheck(role: str) -> None:
    model = LinkHintModel(role)
    phi = rand(3, 2, lo=-2, hi=2, seed=24)
    pm = rand(3, 2, lo=0.2, hi=0.6, seed=25)
    psi = pm * rand(3, 2, lo=0.1, hi=0.9, seed=26)
    # away from the hard switches: x' != 1/2, side != 0
    x = torch.tensor([[0.1, 0.3], [0.45, 0.6], [0.7, 0.95]], dtype=D)
    side = torch.tensor([[0.2, -0.2], [0.1, -0.05], [-0.3, 0.3]], dtype=D)
    inputs = tuple(t.clone().requires_grad_(True) for t in (phi, psi, pm, x, side))
    assert gradcheck(model, inputs)
    check_params(model, (phi, psi, pm, x, side))


def test_system_gradcheck_wrt_parameters() -> None:
    system = HintFuzzySystem.from_dict(paper_defaults(switch_width=0.1, side_switch_width=0.05))
    args = system_inputs(2, 3, seed=27)
    check_params(system, args)


# ---- the whole system: batching, dtype, masks, dicts ------------------------------------


def system_inputs(B: int, J: int, seed: int = 0) -> tuple[torch.Tensor, ...]:
    phi = rand(B, J, lo=-2.2, hi=2.2, seed=seed)
    psi_max = rand(B, J, lo=0.2, hi=0.6, seed=seed + 1)
    x = rand(B, J, lo=0.0, hi=1.0, seed=seed + 2)
    side = rand(B, J, lo=-0.4, hi=0.4, seed=seed + 3)
    is_end = torch.zeros(J, dtype=torch.bool)
    is_end[-1] = True
    return phi, psi_max, x, side, is_end


@pytest.mark.parametrize("B", [1, 3, 6, 7])
@pytest.mark.parametrize("J", [3, 6])
def test_batched_equals_per_episode(B: int, J: int) -> None:
    system = HintFuzzySystem()
    phi, psi_max, x, side, is_end = system_inputs(B, J, seed=B * 10 + J)
    out = system(phi, psi_max, x, side, is_end)
    assert out.psi.shape == out.theta.shape == (B, J)
    for b in range(B):
        one = system(phi[b : b + 1], psi_max[b : b + 1], x[b : b + 1], side[b : b + 1], is_end)
        assert torch.allclose(one.theta[0], out.theta[b], rtol=0, atol=1e-14)
        assert torch.allclose(one.psi[0], out.psi[b], rtol=0, atol=1e-14)
    # one phi for all links (model (1) with (B,) input)
    cone = ConeAngleModel()
    assert torch.allclose(cone(phi[:, 0], psi_max), cone(phi[:, :1].expand(B, J), psi_max))


def test_system_selects_table_per_link_and_masks() -> None:
    system = HintFuzzySystem()
    phi, psi_max, x, side, is_end = system_inputs(4, 3, seed=40)
    out = system(phi, psi_max, x, side, is_end)
    psi = system.cone(phi, psi_max)
    assert torch.allclose(out.theta[:, -1], system.end(phi, psi, psi_max, x)[:, -1])
    assert torch.allclose(out.theta[:, :-1], system.inner(phi, psi, psi_max, x, side)[:, :-1])
    # per-episode end mask (B, J)
    is_end_bj = torch.zeros(4, 3, dtype=torch.bool)
    is_end_bj[:, 1] = True
    out2 = system(phi, psi_max, x, side, is_end_bj)
    assert torch.allclose(out2.theta[:, 1], system.end(phi, psi, psi_max, x)[:, 1])
    # links outside: garbage (NaN) inputs are ignored, values and gradients included
    inside = torch.tensor([[True, True, True], [False, True, True]] * 2)
    phi_bad = phi.clone()
    phi_bad[~inside] = float("nan")
    phi_bad.requires_grad_(True)
    out3 = system(phi_bad, psi_max, x, side, is_end, inside)
    assert torch.isfinite(out3.theta).all() and torch.isfinite(out3.psi).all()
    assert bool((out3.theta[~inside] == 0).all())
    assert torch.allclose(out3.theta[inside], out.theta[inside])
    out3.theta.sum().backward()
    assert torch.isfinite(phi_bad.grad).all()


def test_dtype_follows_input_and_inputs_untouched() -> None:
    system = HintFuzzySystem()
    phi, psi_max, x, side, is_end = system_inputs(3, 3, seed=50)
    ref = system(phi, psi_max, x, side, is_end)
    args32 = [t.float() for t in (phi, psi_max, x, side)]
    copies = [t.clone() for t in args32]
    out32 = system(*args32, is_end)
    assert out32.theta.dtype == out32.psi.dtype == torch.float32
    assert torch.allclose(out32.theta.double(), ref.theta, atol=1e-5)
    for a, c in zip(args32, copies, strict=True):
        assert torch.equal(a, c)
    meta = system(*(t.to("meta") for t in (phi, psi_max, x, side)), is_end.to("meta"))
    assert meta.theta.device.type == "meta"


def test_no_nan_when_memberships_underflow() -> None:
    system = HintFuzzySystem()
    for dtype in (torch.float32, torch.float64):
        phi = torch.tensor([[1e5, -1e5, 50.0]], dtype=dtype, requires_grad=True)
        psi_max = torch.tensor([[0.3, 0.3, 0.3]], dtype=dtype)
        x = torch.tensor([[0.2, 0.7, 1.0]], dtype=dtype)
        side = torch.tensor([[0.1, -0.1, 0.0]], dtype=dtype)
        out = system(phi, psi_max, x, side, torch.tensor([False, False, True]))
        assert torch.isfinite(out.theta).all() and torch.isfinite(out.psi).all()
        out.theta.sum().backward()
        assert torch.isfinite(phi.grad).all()
    # psi far outside [0, psi_max] in the link model, and psi_max = 0
    link = LinkHintModel("inner")
    t = torch.tensor
    assert torch.isfinite(link(t([[0.3]]), t([[1e6]]), t([[0.0]]), t([[0.5]]), t([[1.0]]))).all()


def test_to_dict_from_dict_round_trip() -> None:
    system = HintFuzzySystem.from_dict(paper_defaults(switch_width=0.05, side_switch_width=0.02))
    with torch.no_grad():  # move away from the defaults
        for i, p in enumerate(system.parameters()):
            p.add_(0.01 * (i + 1) * torch.linspace(-1, 1, p.numel(), dtype=D).reshape(p.shape))
    d = json.loads(json.dumps(system.to_dict()))
    back = HintFuzzySystem.from_dict(d)
    args = system_inputs(5, 3, seed=60)
    assert torch.allclose(back(*args).theta, system(*args).theta, rtol=0, atol=1e-12)
    assert back.end.switch_width == 0.05 and back.inner.side_switch_width == 0.02
    d2 = back.to_dict()
    assert d2["inner"]["role"] == "inner"
    assert d2["cone"]["phi_sets"]["centers_deg"] == pytest.approx(
        d["cone"]["phi_sets"]["centers_deg"]
    )


def test_paper_defaults_in_degrees() -> None:
    d = paper_defaults()
    assert d["cone"]["phi_sets"]["centers_deg"] == pytest.approx([-120, -80, -40, 0, 40, 80, 120])
    assert d["end"]["phi_sets"]["sigmas_deg"] == pytest.approx([SIG_DEG] * 7)
    assert d["cone"]["fractions"] == pytest.approx(FRAC)
    assert d["inner"]["psi_sets"]["centers_frac"] == pytest.approx([0.25, 0.5, 0.75])
    assert d["end"]["switch_width"] == 0.0 and d["inner"]["side_switch_width_m"] == 0.0


@pytest.mark.parametrize(
    "path,value",
    [
        (("cone", "phi_sets", "sigmas_deg"), [24.0] * 6 + [0.0]),
        (("cone", "fractions", "PB"), 1.0),
        (("end", "role"), "inner"),
        (("end", "role"), "middle"),
        (("end", "switch_width"), 0.6),
        (("inner", "side_switch_width_m"), -1.0),
        (("inner", "psi_sets", "labels"), ["PS", "PM", "NB"]),
        (("version",), 99),
    ],
)
def test_from_dict_rejects_bad_fields(path: tuple, value: object) -> None:
    d = paper_defaults()
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ConfigError):
        HintFuzzySystem.from_dict(d)


def test_from_dict_rejects_unknown_and_missing_keys() -> None:
    d = paper_defaults()
    d["cone"]["extra"] = 1
    with pytest.raises(ConfigError, match="extra"):
        HintFuzzySystem.from_dict(d)
    d = paper_defaults()
    del d["inner"]["phi_sets"]
    with pytest.raises(ConfigError, match="phi_sets"):
        HintFuzzySystem.from_dict(d)


def test_bad_constructor_settings() -> None:
    with pytest.raises(ConfigError):
        LinkHintModel("middle")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        LinkHintModel("end", switch_width=-0.1)
    with pytest.raises(ConfigError):
        ConeAngleModel(fractions=[0.0, 0.5, 0.75])
    with pytest.raises(ConfigError):
        ConeAngleModel(phi_sigmas=[1.0] * 6)

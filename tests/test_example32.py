"""Tests of the section 3.2 illustrative example (hintik.sim.example32)."""

from __future__ import annotations

import math

import pytest

from hintik.errors import ConfigError
from hintik.sim.example32 import PAPER_CASES, run_example32

Z = PAPER_CASES[0][0]  # 31.25


@pytest.mark.slow  # the paper's training run: about 20 s
def test_default_training_reproduces_paper_behaviour():
    """Default run (noisy hints, sigma = 0.5; about 2 s).

    Tolerance on x^2 + y^2: 4 % of z. The regression target for noisy hints is the
    posterior mean of the solution given (z, hint), which lies inside the circle by the
    factor I1(k)/I0(k), k = sqrt(z)|hint|/sigma^2 ~ 120, i.e. x^2 + y^2 ~ 0.992 z; over
    seeds 0-7 the trained network stayed within 1.8 % of z. 4 % is twice that, and still
    rejects the failure of exact training hints (the output is the hint itself,
    x^2 + y^2 = 29, 7 % off).
    """
    r = run_example32(seed=0)
    for (z, xh, yh), (x, y), zz in (
        (PAPER_CASES[0], r.case1, r.case1_z),
        (PAPER_CASES[1], r.case2, r.case2_z),
    ):
        assert math.copysign(1, x) == math.copysign(1, xh)
        assert math.copysign(1, y) == math.copysign(1, yh)
        assert zz == pytest.approx(x * x + y * y)
        assert abs(zz - z) <= 0.04 * z
        # Near the hint: the radial projection of (5, 2) on the circle is 0.21 away.
        assert math.dist((x, y), (xh, yh)) < 0.6


def test_exact_hints_teach_the_identity():
    """With hint = solution the network learns o = hint, ignoring z (small run)."""
    r = run_example32(seed=0, hint_noise=0.0, n_samples=1000, epochs=300)
    assert math.dist(r.case1, (5.0, 2.0)) < 0.15
    assert math.dist(r.case2, (-5.0, -2.0)) < 0.15
    assert abs(r.case1_z - 29.0) < 1.0  # |hint|^2 = 29, not z = 31.25


def test_deterministic_given_seed():
    a = run_example32(seed=3, n_samples=200, epochs=30)
    b = run_example32(seed=3, n_samples=200, epochs=30)
    c = run_example32(seed=4, n_samples=200, epochs=30)
    assert a == b
    assert a.case1 != c.case1


@pytest.mark.parametrize(
    "kwargs", [{"hints": "exact"}, {"hint_noise": -1.0}, {"n_samples": 0}, {"epochs": 1.5}]
)
def test_bad_arguments_raise(kwargs):
    with pytest.raises(ConfigError):
        run_example32(**kwargs)

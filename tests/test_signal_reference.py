"""The free-release reference of benchmarks/signal_accuracy.py (issue 19): the exact
Euler-Bernoulli modal superposition of the clamped beam released from a static tip load, and
the chain's gauge signals against it."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from flexlink import analytic

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import signal_accuracy as sa  # noqa: E402


def test_closed_form_modes_are_the_analytic_clamped_free_ones():
    """beta_i L, phi_i(L) and phi_i''(x_g) of the overflow-free closed form against
    ``analytic.modes`` (a different basis and normalisation path), first 30 modes."""
    bm = sa.beam()
    b, tip, curv = sa.clamped_free(30, bm.length)
    m = analytic.modes(bm, analytic.Clamped(), analytic.Free(), 30)
    unit = 1.0 / math.sqrt(bm.mu * bm.length)
    assert np.allclose(b, m.beta_l, rtol=1e-13)
    sign = np.sign(tip)
    assert np.allclose(sign * tip * unit, m.phi(np.array([bm.length]))[:, 0], rtol=1e-10)
    assert np.allclose((sign * (b / bm.length) ** 2 * curv * unit).T, m.ddphi(sa.GAUGES), rtol=1e-9, atol=1e-9)


def test_reference_starts_from_the_static_moment_and_sums_to_it():
    """At t = 0 the 2000-mode sum is the static curvature P (L - x) / EI of the tip load, and
    its velocity vanishes (the sum at t = 1 us differs by the second order only)."""
    bm = sa.beam()
    P = 3 * bm.EI * sa.TIP_DEFLECTION / bm.length**3
    static = P * (bm.length - sa.GAUGES) / bm.EI
    ref = sa.reference(np.array([0.0, 1e-7]))
    assert np.allclose(ref[0], static, rtol=2e-4)
    assert np.allclose(ref[1], ref[0], rtol=1e-4)


def test_damped_reference_decays_mode_one_at_its_ratio():
    """Sampled at the first mode's periods, late enough for the higher modes to have died out
    (zeta_k omega_k / omega_3 grows with the mode), the damped signal falls per period by
    exp(-2 pi zeta_1 / sqrt(1 - zeta_1^2)) with the seed's zeta_1 = 0.005."""
    ratios = sa.damping_ratios()
    bm = sa.beam()
    omega1 = (sa.clamped_free(1, bm.length)[0][0] / bm.length) ** 2 * math.sqrt(bm.EI / bm.mu)
    zeta = ratios[0]
    period = 2 * math.pi / (omega1 * math.sqrt(1 - zeta**2))
    y = sa.reference(np.array([40, 41]) * period, ratios)[:, 0]
    # modes 2 and 3 keep 0.0036, 0.003: exp(-0.0036 * 130 * 12) = 0.004 of their amplitude left
    assert abs(y[1] / y[0] / math.exp(-zeta * omega1 * period) - 1) < 2e-2


def test_three_mode_closure_meets_one_percent_band_limited_at_20_elements():
    """The undamped release, 2 s, through the 150 Hz low-pass: the 20-element chain's largest
    gauge error is 1.7 % with the one-mode closure (mode 3 off by +0.017 %, which drifts 0.12
    rad in 2 s), under 1 % with the three-mode closure (+0.0002 %)."""
    errors = []
    for closure in (1, 3):
        row, run = sa.flexlink_chain(20, False, 2.0, closure)
        errors.append(max(sa.band_error_pct(run(True)[0], row["dt"], 2000)))
    assert errors[1] < 1.0 < errors[0], errors


def test_phase_correction_lowers_the_band_limited_error_of_a_coarse_chain():
    """14 elements (three-mode closure) at dt = 1/6 ms: Euler's frequency error
    (omega_3 dt)^2 / 24 = +0.016 % on mode 3 drifts its phase as much as the chain's own error
    does; the hinge armature dt^2 k / 12 takes it out (measured 2.1 -> 1.3 %)."""
    errors = []
    for phase in (False, True):
        row, run = sa.flexlink_chain(14, False, 2.0, 3, phase)
        errors.append(max(sa.band_error_pct(run(True)[0], row["dt"], 2000)))
    assert errors[1] < 0.75 * errors[0], errors


def test_phase_correction_outside_euler_is_one_keyed_error():
    """The correction is Euler's; under RK4 it would detune the modes instead."""
    from conftest import build

    from flexlink.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"seed004_clamped_chain\.toml: simulation\.phase_correction: needs the Euler"):
        build("seed004_clamped_chain", "simulation.phase_correction=true", "simulation.integrator=RK4")

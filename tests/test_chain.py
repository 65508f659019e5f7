"""Rigid-finite-element chain: modes against analytic Euler–Bernoulli, convergence, damping."""

import numpy as np
import pytest
from conftest import build

from flexlink import modal
from flexlink.analysis import mode_table

# Clamped-free beta*L (any vibration textbook, e.g. Blevins, Formulas for Natural Frequency).
CLAMPED_FREE_BETA_L = np.array([1.875104, 4.694091, 7.854757])


def clamped_free_hz(beam) -> np.ndarray:
    return CLAMPED_FREE_BETA_L**2 / (2 * np.pi * beam.length**2) * np.sqrt(beam.EI / beam.mu)


@pytest.mark.parametrize("scenario", ["seed004_clamped_chain", "seed003_tube_chain"])
def test_clamped_modes_within_half_percent(scenario):
    r = build(scenario)
    (name,) = r.links
    table = mode_table(r, name, 3)
    assert np.allclose(table["analytic_hz"], clamped_free_hz(r.links[name].beam), rtol=1e-5)
    assert np.all(np.abs(table["error_pct"]) < 0.5), table["error_pct"]


@pytest.mark.parametrize("link", ["free_hub", "locked_hub"])
def test_lsm_outer_link_with_hub_and_payload_within_one_percent(link):
    r = build("seed002_lsm_outer_chain")
    table = mode_table(r, link, 3)
    assert np.all(np.abs(table["error_pct"]) < 1.0), table["error_pct"]


def test_convergence_is_second_order():
    """Doubling the element count cuts the mode-2 error at least 3x (4x for second order)."""
    errors = []
    for n in (10, 20, 40):
        r = build("seed004_clamped_chain", f"links.beam.elements={n}")
        errors.append(abs(mode_table(r, "beam", 3)["error_pct"][1]))
    assert errors[0] / errors[1] >= 3.0 and errors[1] / errors[2] >= 3.0, errors


def _decays(r, name, count):
    modes, bending = r.bending_modes(name)
    dofs = r.system_dofs(name)
    out = []
    for i in bending[:count]:
        period = 1.0 / modes.hz[i]
        # small amplitude (mass-normalised shape x 1e-4) keeps the decay linear
        out.append(modal.free_decay(r.model, dofs, modes.shapes[:, i], 1e-4, 12 * period, period / 100))
    return modes.hz[bending[:count]], out


def test_requested_damping_realised_by_free_decay(seed004_chain):
    requested = seed004_chain.scenario.links["beam"].damping_ratios
    hz, decays = _decays(seed004_chain, "beam", len(requested))
    for f, zeta, d in zip(hz, requested, decays):
        assert abs(d.damping_ratio / zeta - 1) < 0.05, (f, zeta, d)
        assert abs(d.frequency_hz / f - 1) < 1e-3, (f, d)


def test_numerical_damping_below_five_percent_of_smallest_request():
    """Same beam and timestep rule, damping off: what decays is numerical damping."""
    r = build("seed004_clamped_chain", "links.beam.damping_ratios=[]")
    smallest = 0.003
    _, decays = _decays(r, "beam", 3)
    for d in decays:
        assert abs(d.damping_ratio) < 0.05 * smallest, d


def test_undamped_tube_numerical_damping_below_1e_4():
    r = build("seed003_tube_chain")
    _, decays = _decays(r, "tube", 2)
    for d in decays:
        assert abs(d.damping_ratio) < 1e-4, d

"""Both discretizations against analytic Euler–Bernoulli modes: accuracy at the default element
count, second-order convergence, and modal damping realised (and numerical damping bounded) in
free decay. The chain's error constant is smaller than the flex rod's: its rigid pieces carry
rotary inertia, the rod's vertices are point masses (flexlink/links/flex.py)."""

import numpy as np
import pytest
from conftest import build

from flexlink.analysis import mode_table
from flexlink.modal import free_decay

# Clamped-free beta*L (any vibration textbook, e.g. Blevins, Formulas for Natural Frequency).
CLAMPED_FREE_BETA_L = np.array([1.875104, 4.694091, 7.854757])
# the 3D rod sags under its weight, which couples in-plane bending with twist; the benches'
# planar theory (and the damper design) leave that out
NO_GRAVITY = "simulation.gravity=[0, 0, 0]"
TOLERANCE_PCT = {"chain": 0.5, "flex": 2.0}


@pytest.mark.parametrize("discretization", ["chain", "flex"])
@pytest.mark.parametrize("testbed", ["seed004_clamped", "seed003_tube"])
def test_clamped_modes_at_the_default_element_count(testbed, discretization):
    r = build(f"{testbed}_{discretization}")
    (name,) = r.links
    beam = r.links[name].beam
    table = mode_table(r, name, 3)
    textbook = CLAMPED_FREE_BETA_L**2 / (2 * np.pi * beam.length**2) * np.sqrt(beam.EI / beam.mu)
    assert np.allclose(table.analytic_hz, textbook, rtol=1e-5)
    assert np.all(np.abs(table.error_pct) < TOLERANCE_PCT[discretization]), table.error_pct


@pytest.mark.parametrize("discretization", ["chain", "flex"])
@pytest.mark.parametrize("link", ["free_hub", "locked_hub"])
def test_lsm_outer_link_with_hub_and_payload_within_one_percent(discretization, link):
    table = mode_table(build(f"seed002_lsm_outer_{discretization}"), link, 3)
    assert np.all(np.abs(table.error_pct) < 1.0), table.error_pct


@pytest.mark.parametrize("discretization", ["chain", "flex"])
def test_convergence_is_second_order(discretization):
    """Doubling the element count cuts every mode's error at least 3x (4x for second order)."""
    errors = [np.abs(mode_table(build(f"seed004_clamped_{discretization}", f"links.beam.elements={n}"),
                                "beam", 3).error_pct) for n in (10, 20, 40)]
    assert np.all(errors[0] / errors[1] >= 3.0) and np.all(errors[1] / errors[2] >= 3.0), errors


def decays(r, name, count):
    """Free decays of the first in-plane model modes, released from a small amplitude (the
    mass-normalised shape x 1e-4 keeps them linear)."""
    modes, bending = r.bending_modes(name)
    out = []
    for i in bending[:count]:
        period = 1.0 / modes.hz[i]
        out.append(free_decay(r.model, r.system_dofs(name), modes.shapes[:, i], 1e-4, 12 * period, period / 100))
    return modes.hz[bending[:count]], out


# the flex runs use 10 elements to stay short: the damper design does not depend on the count
SEED004 = {"chain": ("seed004_clamped_chain",), "flex": ("seed004_clamped_flex", "links.beam.elements=10", NO_GRAVITY)}


@pytest.mark.parametrize("discretization", ["chain", "flex"])
def test_requested_damping_realised_by_free_decay(discretization):
    r = build(*SEED004[discretization])
    requested = r.scenario.links["beam"].damping_ratios
    hz, found = decays(r, "beam", len(requested))
    for f, zeta, d in zip(hz, requested, found):
        assert abs(d.damping_ratio / zeta - 1) < 0.05, (f, zeta, d)
        assert abs(d.frequency_hz / f - 1) < 1e-3, (f, d)


@pytest.mark.parametrize("discretization", ["chain", "flex"])
def test_numerical_damping_below_five_percent_of_smallest_request(discretization):
    """Same beam and timestep rule, damping off: what decays is numerical damping."""
    r = build(*SEED004[discretization], "links.beam.damping_ratios=[]")
    smallest = 0.003
    _, found = decays(r, "beam", 3)
    for d in found:
        assert abs(d.damping_ratio) < 0.05 * smallest, d


@pytest.mark.parametrize("discretization", ["chain", "flex"])
def test_undamped_tube_numerical_damping_below_1e_4(discretization):
    overrides = ("links.tube.elements=10", NO_GRAVITY) if discretization == "flex" else ()
    _, found = decays(build(f"seed003_tube_{discretization}", *overrides), "tube", 2)
    for d in found:
        assert abs(d.damping_ratio) < 1e-4, d


def test_planar_flex_rod_keeps_the_modes_at_a_far_larger_timestep():
    """``planar = true``: the rod's vertices move in the bending plane only, so out-of-plane
    bending (the fastest mode of the 3D rod, across the 20 mm width) leaves the model. The
    in-plane modes are those of the 3D rod (within 2 % of analytic), the requested damping is
    realised, and the automatic timestep is at least 10x larger."""
    rod = build("seed004_clamped_flex")
    planar = build("seed004_clamped_flex", "links.beam.planar=true")
    assert planar.model.opt.timestep >= 10 * rod.model.opt.timestep
    table = mode_table(planar, "beam", 3)
    assert np.allclose(table.model_hz, mode_table(rod, "beam", 3).model_hz, rtol=1e-4)
    assert np.all(np.abs(table.error_pct) < TOLERANCE_PCT["flex"])
    hz, found = decays(planar, "beam", 3)
    for zeta, d in zip(planar.scenario.links["beam"].damping_ratios, found):
        assert abs(d.damping_ratio / zeta - 1) < 0.05, (zeta, d)

"""``flexlink modes`` compares like with like: every shipped scenario's model modes against a
reference of the same system — the analytic solution for a classical case, else an independent
Hermite finite-element model of the assembly (``flexlink.analysis.assembly_modes``), itself
checked against the analytic solution and the textbook element matrices."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from conftest import SCENARIOS, build
from test_analytic import fe_frequencies

from flexlink import fem
from flexlink.analysis import ModesError, assembly_modes, mode_table
from flexlink.link_modes import analytic_hz
from flexlink.analytic import Clamped, Free
from flexlink.beam import Beam, Material, Rectangle

FLEXLINK = str(Path(sys.executable).with_name("flexlink"))
# the foundation's bounds (issue 10): chain 0.5 %, a link on a hub 1 %, flex 2 %
SHIPPED = sorted(p.stem for p in SCENARIOS.glob("*.toml"))
UNIT = Beam(1.0, Material(1.0, 1.0 / 12.0), Rectangle(1.0, 12.0))


def bound_pct(spec) -> float:
    return 2.0 if spec.discretization == "flex" else 1.0 if spec.root.kind == "hub" else 0.5


def clamped_free(beam: fem.HermiteBeam) -> np.ndarray:
    """omega [rad/s] of the beam clamped at x = 0 (node 0 removed)."""
    return np.sqrt(scipy.linalg.eigh(beam.stiffness()[2:, 2:], beam.mass()[2:, 2:], eigvals_only=True))


def test_hermite_beam_matches_the_textbook_element_matrices():
    """The quadrature-built matrices give the frequencies of Przemieniecki's closed-form element
    matrices (``test_analytic.fe_frequencies``), clamped-free, to rounding."""
    omega = clamped_free(fem.HermiteBeam(UNIT.length, UNIT.EI, UNIT.mu, 40))
    np.testing.assert_allclose(omega[:6], fe_frequencies(UNIT, Clamped(), Free())[:6], rtol=1e-8)


def test_hermite_beam_converges_with_the_fourth_power():
    """Clamped-free unit beam, omega = (beta L)^2 (Blevins): halving the elements cuts the error
    about 16x."""
    exact = np.array([1.875104068711961, 4.694091132974175]) ** 2
    errors = [np.abs(clamped_free(fem.HermiteBeam(1.0, 1.0, 1.0, n))[:2] / exact - 1) for n in (4, 8)]
    assert np.all(errors[0] / errors[1] > 12) and np.all(errors[1] < 1e-4), errors


@pytest.mark.parametrize("name", ["seed002_lsm_one_link_pd_chain", "seed004_single_link_pd_chain",
                                  "seed001_single_link_pid_chain", "seed004_clamped_chain"])
def test_assembly_reference_is_the_analytic_solution_in_classical_cases(name):
    """Free hub with payload, hub held by friction, hub with a drive's reflected inertia and a tip
    load, clamped: the hand-written assembly energies reproduce the analytic modes of the link
    as built (the transfer-matrix solution where its transducers make it non-uniform: the LSM paper's
    PVDF films, Mohamed 2005's tip accelerometer)."""
    r = build(name)
    (link,) = r.links
    np.testing.assert_allclose(assembly_modes(r, link)[:3], analytic_hz(r, link, 3), rtol=2e-6)


def test_lsm_two_link_shoulder_decouples_at_a_right_angle_elbow():
    """At a 90 deg elbow the shoulder moves the elbow along the outer link, which bending cannot
    load to first order: the assembly's modes are the elbow-on-a-fixed-axis (one-link) ones."""
    right = build("seed002_lsm_two_link_pd_chain")
    one_link = build("seed002_lsm_one_link_pd_chain")
    np.testing.assert_allclose(assembly_modes(right, "outer")[:3], analytic_hz(one_link, "outer", 3), rtol=2e-6)


def test_lsm_two_link_modes_where_the_shoulder_takes_part():
    """At 45 deg and with the links in line (0 deg) the shoulder moves the elbow across the outer
    link (by L_1 theta_s cos(elbow angle)): the free shoulder takes part and mode 1 rises above
    the one-link one, the more the straighter the arm; the model follows the FE reference of the
    assembly (no analytic case) within the chain's 0.5 % there too."""
    one_link = analytic_hz(build("seed002_lsm_one_link_pd_chain"), "outer", 1)[0]
    first = []
    for elbow_deg in (45, 0):
        rig = build("seed002_lsm_two_link_pd_chain", f"arm.elbow_deg={elbow_deg}")
        reference = assembly_modes(rig, "outer")[:3]
        table = mode_table(rig, "outer", 3)
        assert table.reference_hz == pytest.approx(reference.tolist(), rel=1e-12)
        assert np.all(np.abs(table.error_pct) < 0.5), (elbow_deg, table.error_pct)
        assert table.analytic_hz is None and table.analytic_case.startswith("none")
        first.append(reference[0])
    assert first[1] > first[0] > 1.01 * one_link, (first, one_link)


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_scenario_within_the_bounds_of_its_discretization(name):
    r = build(name)
    for link, spec in r.scenario.links.items():
        table = mode_table(r, link)
        print(name, link, table.reference, np.round(table.error_pct, 3))
        assert np.all(np.abs(table.error_pct) < bound_pct(spec)), (link, table.error_pct)


def test_more_modes_than_the_model_has_is_an_error(seed004_chain):
    with pytest.raises(ModesError, match="at most 20"):
        mode_table(seed004_chain, "beam", 50)
    out = subprocess.run([FLEXLINK, "modes", SCENARIOS / "seed004_clamped_chain.toml", "-n", "50"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "--modes 50" in out.stderr

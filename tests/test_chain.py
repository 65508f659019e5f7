"""The chain's clamp closure (flexlink/links/chain.py): its modes converge faster than second
order, and are within 0.5 % from 7 elements, on ends it was not derived on (clamped-free, hubs free and locked with offset, a pinned
root keeps the half piece), and its curvature stays exact in statics."""

import mujoco
import numpy as np
import pytest
from conftest import SCENARIOS, build

from flexlink import modal
from flexlink.links.chain import clamp_gamma
from flexlink.analysis import mode_table
from flexlink.loop import Experiment

CASES = {
    "clamped, free tip": ("seed004_clamped_chain", "beam", ()),
    "free hub with offset (seed 004 drive)": ("seed004_single_link_pd_chain", "beam", ()),
    "locked hub with offset": ("seed004_clamped_chain", "beam",
                               ('links.beam.root={ kind = "hub", inertia = 1e-3, offset = 0.075, locked = true }',)),
    "light hub, small offset": ("seed004_clamped_chain", "beam",
                                ('links.beam.root={ kind = "hub", inertia = 1e-5, offset = 0.01 }',)),
}


@pytest.mark.parametrize("case", CASES)
def test_closure_errors_fall_at_least_6x_per_doubling(case):
    """The largest error of modes 1-3 at 10, 20 and 40 elements: second order would fall 4x
    per doubling; the clamp closure leaves third order (8x), the interior is fourth order.
    (The largest, because a single mode's error may change sign between two counts.)"""
    scenario, link, overrides = CASES[case]
    worst = [np.abs(mode_table(build(scenario, *overrides, f"links.{link}.elements={n}"), link, 3).error_pct).max()
             for n in (10, 20, 40)]
    assert worst[0] >= 6.0 * worst[1] and worst[1] >= 6.0 * worst[2], worst


@pytest.mark.parametrize("case", CASES)
def test_seven_elements_keep_modes_1_to_3_within_half_a_percent(case):
    """The coarse chain the speed benchmark runs (benchmarks/vs_exudyn.py): the closure's
    gamma_7 was solved on the clamped-pinned beam, none of these cases."""
    scenario, link, overrides = CASES[case]
    errors = mode_table(build(scenario, *overrides, f"links.{link}.elements=7"), link, 3).error_pct
    assert np.all(np.abs(errors) < 0.5), errors


def test_clamp_gamma_makes_the_clamped_pinned_chain_exact_and_grows_with_the_element_count():
    """Through MuJoCo (not the closure's own small model): the n-element chain clamped at the
    root and pinned at the tip has the Euler-Bernoulli first mode, beta L = 3.9266; and gamma_n
    increases with n (its limit is not asserted: only the code's own values would give it)."""
    for n in (4, 7, 12):
        table = mode_table(build("seed004_clamped_chain", 'links.beam.tip={ kind = "pinned" }',
                                 f"links.beam.elements={n}"), "beam", 1)
        assert abs(table.error_pct[0]) < 1e-4, (n, table.error_pct)  # 1e-6: finite-difference linearisation
    assert np.all(np.diff([clamp_gamma(n) for n in (7, 20, 200, 400)]) > 0)


@pytest.mark.parametrize("elements", [6, 10, 20])
def test_clamp_closure_beats_uniform_hinges_on_every_mode(elements):
    closure, uniform = (np.abs(mode_table(build("seed004_clamped_chain", f"links.beam.elements={elements}", *extra),
                                          "beam", 3).error_pct) for extra in ((), ("links.beam.clamp_closure=false",)))
    assert np.all(closure < 0.35 * uniform), (closure, uniform)


def test_uniform_hinges_keep_a_pinned_root_fourth_order():
    """A pinned root keeps the half piece (its moment vanishes), which converges like the interior."""
    errors = [np.abs(mode_table(build("seed004_clamped_chain", 'links.beam.root={ kind = "pinned" }',
                                      f"links.beam.elements={n}"), "beam", 3).error_pct) for n in (10, 20)]
    assert np.all(errors[0] >= 6.0 * errors[1]), errors


def _static_tip_load(r, force):
    """Hinge angles of the static equilibrium under a transverse tip force (K q = J^T F)."""
    m, d = r.model, r.data
    link = r.links["beam"]
    mujoco.mj_forward(m, d)
    qfrc = np.zeros(m.nv)
    tip = m.site("beam_tip")
    mujoco.mj_applyFT(m, d, np.array([0.0, force, 0.0]), np.zeros(3), d.site_xpos[tip.id], tip.bodyid[0], qfrc)
    q = np.linalg.solve(modal.linearise(m, link.dofs).K, qfrc[link.dofs])
    d.qpos[m.jnt_qposadr[m.dof_jntid[link.dofs]]] += q
    mujoco.mj_forward(m, d)
    return link


@pytest.mark.parametrize("elements", [6, 20])
def test_static_tip_load_curvature_is_exact_along_the_whole_beam(elements):
    """w''(x) = P (L - x) / EI at every x, the clamp closure's cell included."""
    r = build("seed004_clamped_chain", f"links.beam.elements={elements}")
    P = 0.01
    link = _static_tip_load(r, P)
    L, EI = link.beam.length, link.beam.EI
    x = np.linspace(0.0, L, 201)
    assert np.allclose(link.curvature(r.data, x), P * (L - x) / EI, rtol=1e-4, atol=1e-6 * P * L / EI)


def _rms_error_pct(result, reference, key):
    a, b = np.asarray(result[key]), np.asarray(reference[key])
    return 100 * np.sqrt(np.mean((a - b) ** 2) / np.mean(b**2))


def test_seed004_pd_signals_within_one_percent_rms_of_a_finer_uniform_chain():
    """Mohamed 2005's PD step at the default element count and automatic timestep against 32
    uniform elements at dt = 2e-5 s (modes 1-3 within 0.1 %), over the step's first 0.3 s: hub
    angle and the three strain gauges within 1 % RMS (benchmarks/vs_exudyn.py: against 80
    elements at 5e-6 s over 4 s)."""
    path = SCENARIOS / "seed004_single_link_pd_chain.toml"
    result = Experiment.from_file(path).run(duration=0.3)
    reference = Experiment.from_file(path, ["links.beam.elements=32", "links.beam.clamp_closure=false",
                                            "simulation.dt=2e-5"]).run(duration=0.3)
    for key in ("sensors/hub_angle", "sensors/gauge_045", "sensors/gauge_180", "sensors/gauge_320"):
        assert _rms_error_pct(result, reference, key) < 1.0, (key, _rms_error_pct(result, reference, key))


def test_three_mode_closure_makes_the_clamped_pinned_chain_exact_on_modes_1_to_3():
    """Through MuJoCo, as for gamma_n: ``clamp_closure3`` was solved on the closure's own small
    model of the clamped-pinned chain; built and linearised here, modes 1-3 are Euler-Bernoulli's
    (beta L = 3.9266, 7.0686, 10.2102)."""
    for n in (7, 12):
        table = mode_table(build("seed004_clamped_chain", 'links.beam.tip={ kind = "pinned" }', f"links.beam.elements={n}",
                                 "links.beam.clamp_closure_modes=3"), "beam", 3)
        assert np.all(np.abs(table.error_pct) < 1e-4), (n, table.error_pct)


@pytest.mark.parametrize("case", CASES)
def test_three_mode_closure_on_ends_it_was_not_derived_on(case):
    """Modes 1-5 at 20 elements against the analytic ones: the three-mode closure cuts the
    largest error at least 4x on the clamped root and the hubs with the seed's offset (Mohamed
    2005 clamped: 0.068 -> 0.0033 %), and is no worse on the light hub, whose error is not the
    clamp's (there mode 5: -0.065 -> -0.039 %)."""
    scenario, link, overrides = CASES[case]
    one, three = (np.abs(mode_table(build(scenario, *overrides, f"links.{link}.elements=20", *extra), link, 5).error_pct).max()
                  for extra in ((), (f"links.{link}.clamp_closure_modes=3",)))
    assert three <= (1.0 if case == "light hub, small offset" else 0.25) * one, (one, three)


def test_three_mode_closure_keeps_the_static_curvature_exact():
    """The closure changes the first two hinges' stiffness; their moments still carry the load."""
    r = build("seed004_clamped_chain", "links.beam.elements=12", "links.beam.clamp_closure_modes=3")
    P = 0.01
    link = _static_tip_load(r, P)
    L, EI = link.beam.length, link.beam.EI
    x = np.linspace(0.0, L, 201)
    assert np.allclose(link.curvature(r.data, x), P * (L - x) / EI, rtol=1e-4, atol=1e-6 * P * L / EI)

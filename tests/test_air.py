"""Air drag on a chain link (flexlink/links/chain.py ``_drag_box``, simulation.air) against the
equivalent-linearised damping of quadratic drag, and the overlay scenario keys around it.

Equivalent damping. A mode w(x, t) = a phi(x) cos(omega t) with phi(L) = 1 (a: the tip
amplitude) under the drag per length f = -1/2 rho C_d b |w'| w' (w' = dw/dt) dissipates per cycle
E_d = 1/2 rho C_d b int_0^L |phi|^3 dx int_0^T |a omega sin|^3 dt = (4/3) rho C_d b a^3 omega^2 I_3,
with int_0^{2 pi} |sin|^3 = 8/3 and I_3 = int_0^L |phi|^3 dx. A viscous modal damper
c = 2 zeta omega m (m = int mu phi^2 dx, the modal mass) dissipates pi c omega a^2, so
zeta_eq = E_d / (2 pi m omega^2 a^2) = 2 rho C_d b a I_3 / (3 pi m): the decrement of the
half cycle from a_k to a_k+1 is pi zeta_eq at their geometric mean. phi, I_3 and m come from the
analytic clamped-free mode (flexlink.analytic), not from the chain.
"""

import mujoco
import numpy as np
import pytest
from scipy.signal import find_peaks

from flexlink import analytic, rig, scenario

STRIP = """
name = "strip"
[links.strip]
length = 0.5
elements = 10
material = { young = 209e9, density = 7850 }
section = { kind = "rectangle", thickness = 0.001, width = 0.02 }
drag_coefficient = 1.5
[simulation]
air = { density = 1.2, viscosity = 0.0 }
"""


def zeta_eq(beam, rho, cd, tip_amplitude):
    x = np.linspace(0.0, beam.length, 20001)
    phi = analytic.modes(beam, analytic.Clamped(), analytic.Free(), 1).phi(x)[0]
    phi = phi / phi[-1]
    i3, m = np.trapezoid(np.abs(phi) ** 3, x), np.trapezoid(beam.mu * phi**2, x)
    return 2.0 * rho * cd * beam.section.width * tip_amplitude * i3 / (3.0 * np.pi * m)


def decay(built, amplitude, periods=3.0):
    """Tip peaks |w(L)| of a release from rest in mode 1 with tip deflection ``amplitude``."""
    m, link = built.model, built.links["strip"]
    modes, bending = built.bending_modes("strip")
    shape, omega = modes.shapes[:, bending[0]], modes.omega[bending[0]]
    d = mujoco.MjData(m)
    qadr = m.jnt_qposadr[m.dof_jntid[link.dofs]]
    L = link.beam.length
    d.qpos[qadr] = 1e-6 * shape
    mujoco.mj_forward(m, d)
    d.qpos[qadr] = shape * 1e-6 * amplitude / link.deflection(d, [L])[0]
    mujoco.mj_forward(m, d)
    tip = []
    for _ in range(int(periods * 2 * np.pi / omega / m.opt.timestep)):
        mujoco.mj_step(m, d)
        tip.append(link.deflection(d, [L])[0])
    tip = np.abs(tip)
    return tip[find_peaks(tip)[0]]


@pytest.fixture(scope="module")
def strip(tmp_path_factory):
    path = tmp_path_factory.mktemp("air") / "strip.toml"
    path.write_text(STRIP)
    return path


@pytest.mark.parametrize("amplitude", [0.03, 0.1])
def test_free_decay_matches_equivalent_linearised_drag(strip, amplitude):
    """At 0.03 m and 0.1 m tip amplitude (6 % and 20 % of L) the mean half-cycle decrement over
    three periods is within 10 % of pi zeta_eq at the peaks' geometric mean (module docstring)."""
    s = scenario.load(strip)
    peaks = decay(rig.build(s), amplitude)
    measured = np.log(peaks[:-1] / peaks[1:]) / np.pi
    expected = zeta_eq(s.links["strip"].beam(), 1.2, 1.5, np.sqrt(peaks[:-1] * peaks[1:]))
    assert len(measured) >= 4
    assert np.mean(measured / expected) == pytest.approx(1.0, abs=0.10), measured / expected


def test_no_air_no_decay(strip):
    """The same release in vacuum (simulation.air left out) keeps its amplitude (the undamped
    chain under semi-implicit Euler): the decay above is the drag's."""
    data = scenario.read_layers(strip)
    del data["simulation"]["air"]
    del data["links"]["strip"]["drag_coefficient"]
    vacuum = scenario.Scenario.model_validate(data)
    peaks = decay(rig.build(vacuum), 0.1, periods=2.0)
    assert peaks.min() / peaks.max() > 0.995


def test_drag_needs_air_and_a_chain(strip, tmp_path):
    path = tmp_path / "vacuum.toml"
    path.write_text(STRIP.replace("air = { density = 1.2, viscosity = 0.0 }", ""))
    with pytest.raises(scenario.ScenarioError, match=r"vacuum.toml: links.strip.drag_coefficient: needs simulation.air"):
        scenario.load(path)
    with pytest.raises(scenario.ScenarioError, match="drag_coefficient applies to the chain discretization"):
        scenario.load(strip, ['links.strip.discretization="flex"'])


def test_overlay_extends_its_base(strip, tmp_path):
    """An overlay (``extends``) is its base with its keys set as --set would; a key the base
    has no table for is a one-line error naming the overlay."""
    overlay = tmp_path / "overlay.toml"
    overlay.write_text(f'extends = "{strip}"\nname = "strip_overlay"\nlinks.strip.drag_coefficient = 1.9\n')
    s = scenario.load(overlay)
    assert (s.name, s.links["strip"].drag_coefficient, s.links["strip"].length) == ("strip_overlay", 1.9, 0.5)
    overlay.write_text(f'extends = "{strip}"\nlinks.rod.length = 1.0\n')
    with pytest.raises(scenario.ScenarioError, match=r"overlay.toml: links.rod.length: no key 'links.rod'"):
        scenario.load(overlay)
    overlay.write_text('extends = "overlay.toml"\n')
    with pytest.raises(scenario.ScenarioError, match="a cycle"):
        scenario.load(overlay)

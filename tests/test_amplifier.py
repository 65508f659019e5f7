"""An actuator's amplifier (flexlink.instruments.electrical.Amplifier) and a controller's
computation delay against their analytic phase lag: a first-order pole lags by
atan(omega / w_c), a second-order one by atan2(2 zeta omega w_c, w_c^2 - omega^2), a delay of n
samples at rate f_s by n omega / f_s. Phases from a least-squares sinusoid fit of the steady
state, at 20, 100 and 300 Hz sampled at 10 kHz (where the sampling's own aliasing is below
0.1 deg). The amplifier's samples are the means of its output over the coming interval under
the held command, so their amplitude carries the D/A hold's and the mean's sinc(omega T / 2)."""

import math

import numpy as np
import pytest

from flexlink.instruments.electrical import Amplifier
from flexlink.loop import Experiment

FS, FC = 10000.0, 200.0
FREQUENCIES = (20.0, 100.0, 300.0)


def phase_deg(t, y, f):
    X = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
    a, b = np.linalg.lstsq(X, y, rcond=None)[0]
    return math.degrees(math.atan2(b, a)), math.hypot(a, b)


@pytest.mark.parametrize("order", [1, 2])
def test_amplifier_pole_phase_and_gain(order):
    w = 2 * np.pi * np.array(FREQUENCIES)
    wc = 2 * np.pi * FC
    if order == 1:
        analytic = -np.degrees(np.arctan(w / wc))
        gain = 1 / np.sqrt(1 + (w / wc) ** 2)
    else:
        zeta = 0.5
        analytic = -np.degrees(np.arctan2(2 * zeta * w * wc, wc**2 - w**2))
        gain = wc**2 / np.abs(wc**2 - w**2 + 2j * zeta * w * wc)
    for f, lag, g in zip(FREQUENCIES, analytic, gain):
        amp = Amplifier(bandwidth_hz=FC, order=order, damping=0.5).realise()
        t = np.arange(4000) / FS
        y = np.array([amp(tk, math.sin(2 * math.pi * f * tk)) for tk in t])
        phase, amplitude = phase_deg(t[2000:], y[2000:], f)
        assert phase == pytest.approx(lag, abs=0.1), f
        # the samples are interval means of the output to a held input: two sinc(omega T / 2)
        assert amplitude == pytest.approx(g * np.sinc(f / FS) ** 2, rel=5e-4), f


def test_slew_rate_limits_a_step():
    """A unit step through a slew limit of 100 /s (no low-pass) ramps over 10 ms."""
    amp = Amplifier(slew_rate=100.0).realise()
    t = np.arange(200) / FS
    y = np.array([amp(tk, 1.0) for tk in t])
    assert y[0] == 0.0 and np.max(np.diff(y)) == pytest.approx(100.0 / FS)
    assert np.argmax(y >= 1.0 - 1e-12) == 100 and y[-1] == 1.0


RIG = """
name = "amp"
[links.strip]
length = 0.3
elements = 4
material = {{ young = 209e9, density = 7850 }}
section = {{ kind = "rectangle", thickness = 0.002, width = 0.02 }}
[simulation]
record_rate = {fs}
[actuators.push]
kind = "joint_force"
joint = "strip_hinge0"
amplifier = {{ bandwidth_hz = {fc} }}
[controllers.sine]
kind = "open_loop"
rate = {fs}
outputs = ["push"]
delay = {delay}
signal = {{ kind = "sine", frequency_hz = {f} }}
"""


@pytest.mark.parametrize("f", FREQUENCIES)
def test_delay_and_amplifier_in_the_loop(tmp_path, f):
    """The joint force the loop applies (qfrc_applied at each sample instant) lags the sine
    command by atan(omega / w_c) + 3 omega / f_s with a 3-sample delay and a 200 Hz pole."""
    path = tmp_path / "amp.toml"
    path.write_text(RIG.format(fs=FS, fc=FC, delay=3, f=f))
    exp = Experiment.from_file(path)
    dof = exp.rig.model.joint("strip_hinge0").dofadr[0]
    t, force = [], []
    exp.start(on_sample=lambda tk, data: (t.append(tk), force.append(data.qfrc_applied[dof])))
    exp.advance(until=0.2)
    t, force = np.array(t), np.array(force)
    keep = t >= 0.1
    phase, _ = phase_deg(t[keep], force[keep], f)
    w = 2 * math.pi * f
    expected = -math.degrees(math.atan(w / (2 * math.pi * FC)) + 3 * w / FS)
    assert phase == pytest.approx(expected, abs=0.1)


def test_delay_true_is_one_sample(tmp_path):
    path = tmp_path / "amp.toml"
    path.write_text(RIG.format(fs=FS, fc=FC, delay="true", f=20.0))
    assert Experiment.from_file(path).controllers["sine"].config.delay == 1

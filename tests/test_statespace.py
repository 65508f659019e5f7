"""The ``statespace`` controller kind: x[k+1] = A x[k] + B y[k], u[k] = C x[k] + D y[k] in the
loop, from inline matrices, an .npz file or a design function."""

import control
import numpy as np
import pytest
from conftest import experiment

from flexlink.errors import ScenarioError
from flexlink.registry import DESIGNS

A, B, C, D = [[0.9, 0.1], [0.0, 0.5]], [[1.0], [2.0]], [[3.0, -1.0]], [[0.5]]


def table(source: str) -> str:
    return f"""
[controllers.k]
kind = "statespace"
rate = 1000.0
inputs = ["tip"]
outputs = ["pzt"]
{source}
"""


def check_law(result):
    """The recorded commands are the difference equations run on the recorded inputs."""
    y = result["sensors/tip"]
    u = result["controllers/k/pzt"]
    x = np.zeros(2)
    expected = []
    for yk in y:
        expected.append((np.array(C) @ x + np.array(D) @ [yk])[0])
        x = np.array(A) @ x + np.array(B) @ [yk]
    np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-15)
    assert np.abs(y).max() > 0  # the hub step moved the tip


def test_inline_matrices_run_their_difference_equations(tmp_path):
    exp = experiment(tmp_path, "seed001_single_link_pid_chain", table(f"A = {A}\nB = {B}\nC = {C}\nD = {D}"))
    check_law(exp.run(0.2))


def test_npz_file_beside_the_scenario(tmp_path):
    np.savez(tmp_path / "k.npz", A=A, B=B, C=C, D=D, dt=1e-3)
    exp = experiment(tmp_path, "seed001_single_link_pid_chain", table('file = "k.npz"'))
    check_law(exp.run(0.2))


def test_npz_for_another_rate_is_refused_naming_the_key(tmp_path):
    np.savez(tmp_path / "k.npz", A=A, B=B, C=C, D=D, dt=1e-4)
    with pytest.raises(ScenarioError, match=r"controllers\.k.*file.*dt = 0\.0001"):
        experiment(tmp_path, "seed001_single_link_pid_chain", table('file = "k.npz"'))


def test_matrices_that_do_not_fit_are_refused(tmp_path):
    with pytest.raises(ScenarioError, match=r"controllers\.k.*do not fit"):
        experiment(tmp_path, "seed001_single_link_pid_chain", table(f"A = {A}\nB = [[1.0]]\nC = {C}\nD = {D}"))


# ---- design functions ------------------------------------------------------------------------
KP, KD = 2.0, 0.05  # V/m, V s/m


@DESIGNS.register("test_discrete_pd")
def discrete_pd(plant, rate, inputs, outputs, kp, kd):
    """u[k] = -(kp y[k] + kd (y[k] - y[k-1]) rate): the backward-difference PD, realised with
    the state x[k] = y[k-1]."""
    assert inputs == ["tip"] and outputs == ["pzt"] and "tip" in plant.channels and "pzt" in plant.actuators
    return [[0.0]], [[1.0]], [[kd * rate]], [[-(kp + kd * rate)]]


@DESIGNS.register("test_lowpass")
def lowpass(plant, rate, inputs, outputs, hz):
    """The continuous first-order low-pass a / (s + a), a = 2 pi hz."""
    a = 2 * np.pi * hz
    return control.ss([[-a]], [[a]], [[1.0]], [[0.0]])


@DESIGNS.register("test_wrong_rate")
def wrong_rate(plant, rate, inputs, outputs):
    return control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 2.0 / rate)


@DESIGNS.register("test_two_outputs")
def two_outputs(plant, rate, inputs, outputs):
    return [[0.5]], [[1.0]], [[1.0], [2.0]], [[0.0], [0.0]]


def design_table(name: str, parameters: str = "") -> str:
    return table(f'design = "{name}"' + (f"\nparameters = {{ {parameters} }}" if parameters else ""))


def test_a_design_function_runs_as_its_matrices_from_an_npz(tmp_path):
    """The discrete PD from its design function and the same matrices written to an .npz give
    the same run, bit for bit, and the law is the PD on the recorded tip."""
    designed = experiment(tmp_path, "seed001_single_link_pid_chain",
                          design_table("test_discrete_pd", f"kp = {KP}, kd = {KD}")).run(0.2)
    rate = 1000.0
    np.savez(tmp_path / "pd.npz", A=[[0.0]], B=[[1.0]], C=[[KD * rate]], D=[[-(KP + KD * rate)]], dt=1 / rate)
    stored = experiment(tmp_path, "seed001_single_link_pid_chain", table('file = "pd.npz"')).run(0.2)
    for key in designed.keys():
        np.testing.assert_array_equal(designed[key], stored[key], err_msg=key)
    y, u = designed["sensors/tip"], designed["controllers/k/pzt"]
    previous = np.concatenate([[0.0], y[:-1]])
    np.testing.assert_allclose(u, -(KP * y + KD * (y - previous) * rate), rtol=1e-12, atol=1e-15)
    assert np.abs(y).max() > 0


def test_a_continuous_design_is_held_at_the_rate(tmp_path):
    """a / (s + a) under a zero-order hold at T = 1 ms is x[k+1] = e^(-aT) x + (1 - e^(-aT)) y,
    u = x (the exact step-invariant equivalent of a first-order lag)."""
    hz, T = 50.0, 1e-3
    result = experiment(tmp_path, "seed001_single_link_pid_chain", design_table("test_lowpass", f"hz = {hz}")).run(0.2)
    y, u = result["sensors/tip"], result["controllers/k/pzt"]
    pole = np.exp(-2 * np.pi * hz * T)
    x, expected = 0.0, []
    for yk in y:
        expected.append(x)
        x = pole * x + (1 - pole) * yk
    np.testing.assert_allclose(u, expected, rtol=1e-9, atol=1e-18)


@pytest.mark.parametrize("tables, message", [
    (design_table("no_such_design"), r"controllers\.k: design: unknown controller design kind 'no_such_design'"),
    (design_table("test_discrete_pd", "kp = 1.0"), r"controllers\.k: parameters: test_discrete_pd does not take them"),
    (design_table("test_wrong_rate"), r"controllers\.k: design: test_wrong_rate returned a controller for dt = 0\.002 s"),
    (design_table("test_two_outputs"), r"controllers\.k: design: test_two_outputs: a 2x1 controller for 1 outputs"),
    (table('design = "test_lowpass"\nfile = "k.npz"'), r"controllers\.k.*give one of file, design, or all of A, B, C, D"),
    (table('file = "k.npz"\nparameters = { hz = 1.0 }'), r"controllers\.k.*parameters are the design function's"),
])
def test_design_errors_name_the_key(tmp_path, tables, message):
    with pytest.raises(ScenarioError, match=message):
        experiment(tmp_path, "seed001_single_link_pid_chain", tables)

"""The ``statespace`` controller kind: x[k+1] = A x[k] + B y[k], u[k] = C x[k] + D y[k] in the
loop, from inline matrices or an .npz file."""

import numpy as np
import pytest
from conftest import experiment

from flexlink.errors import ScenarioError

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

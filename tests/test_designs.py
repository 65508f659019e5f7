"""The built-in designs of the statespace kind (``flexlink.registry.DESIGNS``): a scenario that
names one gets the controller that ``flexlink synthesize`` / ``flexlink identify`` writes for the
same rig, so the offline ``.npz`` and the design at build time are one design."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS

from flexlink.loop import Experiment
from flexlink.registry import DESIGNS

FLEXLINK = str(Path(sys.executable).with_name("flexlink"))


def named(tmp_path: Path, name: str, file: str, design: str) -> Path:
    """The shipped scenario ``name`` with its controller ``file = ...`` replaced by ``design``."""
    text = (SCENARIOS / f"{name}.toml").read_text()
    assert f'file = "{file}"' in text
    path = tmp_path / f"{name}.toml"
    path.write_text(text.replace(f'file = "{file}"', design))
    return path


def test_the_papers_designs_are_registered():
    assert {"hinf", "lsdp", "mu", "arx_lqg"} <= set(DESIGNS.kinds())


def test_a_scenario_naming_hinf_gets_the_shipped_synthesized_controller(tmp_path):
    """The hub-angle paper's H-inf design at build time on the robust scenario's rig (its hub PID closed,
    the 0.4 kg tip load as the perturbed model) against the .npz that ``flexlink synthesize``
    wrote from the PID scenario: the same rig, so the same matrices to rounding."""
    path = named(tmp_path, "seed001_single_link_robust_chain", "controllers/seed001_hinf.npz", 'design = "hinf"')
    made = Experiment.from_file(path).controllers["pzt_robust"]
    with np.load(SCENARIOS / "controllers" / "seed001_hinf.npz") as shipped:
        for m in "ABCD":
            np.testing.assert_allclose(getattr(made, m), shipped[m], rtol=1e-9, atol=0)


CHIRP = '{kind = "chirp", f0_hz = 1.0, f1_hz = 1000.0, duration = 2.0, amplitude = 1.0}'
COARSE = ["links.tube.elements=6", "links.tube.damping_ratios=[0.005, 0.005, 0.005, 0.005, 0.005, 0.005]"]


def test_a_scenario_naming_arx_lqg_gets_the_controller_flexlink_identify_writes(tmp_path):
    """The tube paper's ARX-LQG design at build time (a 2 s chirp on the controller's actuator, ARX(12,
    12) to its input channel, LQG) against ``flexlink identify --design lqg`` on the same chirp
    of the identification scenario (a 6-element tube: the 30 s study is the reproduction)."""
    design = f'design = "arx_lqg"\nparameters = {{ excitation = {CHIRP}, duration = 2.0, na = 12, nb = 12 }}'
    path = named(tmp_path, "seed003_tube_arx_control_chain", "controllers/seed003_arx_lqg.npz", design)
    made = Experiment.from_file(path, COARSE).controllers["lqg"]
    out = subprocess.run([FLEXLINK, "identify", str(SCENARIOS / "seed003_tube_arx_chain.toml"), "--input", "mfc2",
                          "--output", "mfc2", "--na", "12", "--nb", "12", "--duration", "2", "--design", "lqg",
                          "-o", str(tmp_path / "k.npz"), *[a for o in COARSE for a in ("--set", o)],
                          "--set", f"controllers.chirp.signal={CHIRP}"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    with np.load(tmp_path / "k.npz") as written:
        for m in "ABCD":
            np.testing.assert_allclose(getattr(made, m), written[m], rtol=1e-9, atol=0)


def test_a_design_with_two_inputs_is_a_one_line_error(tmp_path):
    path = named(tmp_path, "seed001_single_link_robust_chain", "controllers/seed001_hinf.npz", 'design = "hinf"')
    path.write_text(path.read_text().replace('inputs = ["tip"]', 'inputs = ["tip", "hub_angle"]'))
    with pytest.raises(Exception, match="controllers.pzt_robust: hinf: one input channel and one output actuator"):
        Experiment.from_file(path)

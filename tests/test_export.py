"""``flexlink export``: actuators that act from Python are named in the file, native motors are in it."""

import mujoco
from conftest import SCENARIOS

from flexlink.export import mjcf
from flexlink.loop import Experiment


def test_actuators_applied_from_python_are_listed_in_a_comment(tmp_path):
    exp = Experiment.from_file(SCENARIOS / "seed000_3prr_circle_chain.toml")
    xml = mjcf(exp)
    comment = xml[xml.index("<!--") : xml.index("-->")]
    for name in exp.actuators:  # three slider forces and nine PZT pairs, none native
        assert f"  {name}: " in comment
    path = tmp_path / "prr.xml"
    path.write_text(xml)
    assert mujoco.MjModel.from_xml_path(str(path)).nu == 0


def test_native_motors_are_exported_without_a_note():
    exp = Experiment.from_file(SCENARIOS / "seed004_single_link_pd_chain.toml")
    xml = mjcf(exp)
    assert "<!--" not in xml.split("\n", 2)[1] and mujoco.MjModel.from_xml_string(xml).nu == 1

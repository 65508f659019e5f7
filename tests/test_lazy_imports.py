"""Start-up stays cheap: the command line, a bad scenario and the seed-004 PD build import only
what they use (issue 19 goal 2; benchmarks/startup.py times it). One fresh interpreter walks the
stages and reports which heavy libraries each left in ``sys.modules``."""

import json
import subprocess
import sys
import textwrap

from conftest import SCENARIOS

HEAVY = ["numpy", "mujoco", "scipy", "scipy.interpolate", "scipy.signal", "control", "rerun", "matplotlib", "dask",
         "pyarrow"]

SCRIPT = textwrap.dedent("""
    import json, sys
    heavy = {heavy!r}
    seen = {{}}
    loaded = lambda: sorted(m for m in heavy if m in sys.modules)
    import flexlink.cli
    seen["cli"] = loaded()
    from flexlink import scenario
    from flexlink.errors import ScenarioError
    try:
        scenario.load({scenario!r}, ["simulation.duraton=1"])
    except ScenarioError as exc:
        seen["error"] = str(exc)
    seen["bad key"] = loaded()
    from flexlink.loop import Experiment
    Experiment.from_file({scenario!r})
    seen["build"] = loaded()
    seen["plugins"] = sorted(m for m in sys.modules if m.startswith("flexlink.controllers.")
                             or m.startswith("flexlink.arms."))
    print(json.dumps(seen))
""")


def test_cli_error_and_pd_build_import_only_what_they_use():
    scenario = str(SCENARIOS / "seed004_single_link_pd_chain.toml")
    out = subprocess.run([sys.executable, "-c", SCRIPT.format(heavy=HEAVY, scenario=scenario)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    seen = json.loads(out.stdout.splitlines()[-1])
    assert seen["cli"] == []  # --version and argument errors: no numerics at all
    assert seen["error"].endswith("simulation.duraton: unknown key")
    assert seen["bad key"] == ["mujoco", "numpy"]  # the kinds' configs validate without scipy
    # the PD build: no python-control, plotting, recording or sweep machinery
    assert not set(seen["build"]) & {"control", "rerun", "matplotlib", "dask", "pyarrow", "scipy.signal"}
    # only the kinds the scenario names are loaded: rotary arm, pid controller
    assert seen["plugins"] == ["flexlink.arms.base", "flexlink.arms.rotary", "flexlink.controllers.base",
                               "flexlink.controllers.pid"]

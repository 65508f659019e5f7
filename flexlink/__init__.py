"""flexlink: a MuJoCo 4 testbed for flexible-link manipulators with piezoelectric sensing and
actuation. Layers (bottom to top): beam physics and analytic modes, link discretizations,
arms and rigs, instruments, controllers, the experiment loop, outputs, front ends.

Python API::

    import flexlink
    exp = flexlink.Experiment.from_file("scenarios/seed004_single_link_pd_chain.toml")
    result = exp.run(duration=2.0)
    t, hub = result.t("sensors/hub_angle"), result["sensors/hub_angle"]
"""

__version__ = "0.1.0"

_API = {"Experiment": "flexlink.loop", "Result": "flexlink.loop", "load": "flexlink.scenario",
        "build": "flexlink.rig", "run_one": "flexlink.runner"}


def __getattr__(name: str):
    """The API names import lazily, so ``import flexlink`` (and the CLI) starts fast."""
    if name in _API:
        import importlib

        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'flexlink' has no attribute {name!r}")

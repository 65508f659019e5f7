"""Layer 6: a scenario's rig with its instruments and controllers, made through the registries.

The sensors, actuators and controllers are made by kind (``flexlink.registry``), the
instruments attached to the rig as it is built and bound to it after, then the controllers
bound and designed on the ``Plant``. An instrument's or a controller's config error becomes
one line naming its scenario key (``keyed``). A scenario that differs from an assembled one only
in its controllers and seed (``same_rig``: a sweep's gains, references, signals, noise seeds)
may take that assembly's rig and instruments and make only its controllers anew.
"""

from __future__ import annotations

import copy
import dataclasses
from contextlib import contextmanager
from dataclasses import dataclass

import mujoco

from flexlink import rig as rig_mod
from flexlink.controllers.base import Plant
from flexlink.errors import ScenarioError, keyed
from flexlink.instruments.base import InstrumentError
from flexlink.registry import ACTUATORS, CONTROLLERS, SENSORS
from flexlink.scenario import Scenario


@dataclass(frozen=True)
class Assembly:
    """The built rig and its bound instruments and designed controllers, by name in scenario
    order; ``bound`` is the rig's data as the instruments were bound (what the controllers are
    designed on)."""

    rig: rig_mod.Rig
    sensors: dict
    actuators: dict
    controllers: dict
    bound: mujoco.MjData


def same_rig(a: Scenario, b: Scenario) -> bool:
    """Whether scenario ``b`` builds the rig and instruments of ``a``: the same file, equal in
    everything but their controllers, ``simulation.seed`` and ``simulation.duration``, and the
    same sample period (the controllers' rates set the timestep, ``rig.sample_period``)."""
    def rig_part(s: Scenario) -> dict:
        return s.model_dump(exclude={"controllers": True, "simulation": {"seed", "duration"}})

    return (a.source == b.source and rig_mod.sample_period(a) == rig_mod.sample_period(b)
            and rig_part(a) == rig_part(b))


@contextmanager
def keyed_errors(source: str, section: str, name: str):
    """Turn an instrument's config error into a one-line scenario error naming the key."""
    try:
        yield
    except InstrumentError as exc:
        raise keyed(source, f"{section}.{name}.{exc.key}", str(exc)) from None
    except ScenarioError:
        raise
    except ValueError as exc:
        raise keyed(source, f"{section}.{name}", str(exc)) from None


def assemble(scenario: Scenario, reuse: Assembly | None = None, design: bool = True) -> Assembly:
    """Make, attach, bind and design everything the scenario names (see the module docstring).
    With ``reuse``, an assembly of a scenario with the same rig (``same_rig``), its rig and
    instruments are kept, the rig's data put back as they were bound, and only the controllers
    are made and designed anew; without ``design`` the controllers are bound but not designed
    (their wiring, no gains)."""
    source = scenario.source

    def make(registry, section: str) -> dict:
        out = {}
        for name, config in getattr(scenario, section).items():
            with keyed_errors(source, section, name):
                out[name] = registry.get(config.kind)(name, config)
        return out

    if reuse is not None:
        rig = dataclasses.replace(reuse.rig, scenario=scenario)  # the same model and data
        mujoco.mj_copyData(rig.data, rig.model, reuse.bound)
        return _designed(scenario, rig, reuse.sensors, reuse.actuators, make(CONTROLLERS, "controllers"), reuse.bound,
                         design)
    instruments = {"sensors": make(SENSORS, "sensors"), "actuators": make(ACTUATORS, "actuators")}
    controllers = make(CONTROLLERS, "controllers")

    def each(step: str, rig: rig_mod.Rig) -> None:
        for section, members in instruments.items():
            for name, inst in members.items():
                with keyed_errors(source, section, name):
                    getattr(inst, step)(rig)

    rig = rig_mod.build(scenario, attach=lambda built: each("attach", built))
    each("bind", rig)
    return _designed(scenario, rig, instruments["sensors"], instruments["actuators"], controllers, copy.copy(rig.data),
                     design)


def _designed(scenario: Scenario, rig: rig_mod.Rig, sensors: dict, actuators: dict, controllers: dict,
              bound: mujoco.MjData, design: bool) -> Assembly:
    """The assembly with its controllers bound to the rig and (``design``) designed on its plant."""
    plant = Plant(rig, sensors, actuators, controllers)
    for name, ctrl in controllers.items():
        with keyed_errors(scenario.source, "controllers", name):
            ctrl.bind(rig)
            if design:
                ctrl.design(plant)
    return Assembly(rig, sensors, actuators, controllers, bound)

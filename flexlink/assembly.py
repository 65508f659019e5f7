"""Layer 6: a scenario's rig with its instruments and controllers, made through the registries.

The sensors, actuators and controllers are made by kind (``flexlink.registry``), the
instruments attached to the rig as it is built and bound to it after, then the controllers
bound and designed on the ``Plant``. An instrument's or a controller's config error becomes
one line naming its scenario key (``keyed``).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

from flexlink import rig as rig_mod
from flexlink.controllers.base import Plant
from flexlink.errors import ScenarioError, keyed
from flexlink.instruments.base import InstrumentError
from flexlink.registry import ACTUATORS, CONTROLLERS, SENSORS
from flexlink.scenario import Scenario


@dataclass(frozen=True)
class Assembly:
    """The built rig and its bound instruments and designed controllers, by name in scenario order."""

    rig: rig_mod.Rig
    sensors: dict
    actuators: dict
    controllers: dict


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


def assemble(scenario: Scenario, design: bool = True) -> Assembly:
    """Make, attach, bind and design everything the scenario names (see the module docstring);
    without ``design`` the controllers are bound but not designed (their wiring, no gains)."""
    source = scenario.source

    def make(registry, section: str) -> dict:
        out = {}
        for name, config in getattr(scenario, section).items():
            with keyed_errors(source, section, name):
                out[name] = registry.get(config.kind)(name, config)
        return out

    instruments = {"sensors": make(SENSORS, "sensors"), "actuators": make(ACTUATORS, "actuators")}
    controllers = make(CONTROLLERS, "controllers")

    def each(step: str, rig: rig_mod.Rig) -> None:
        for section, members in instruments.items():
            for name, inst in members.items():
                with keyed_errors(source, section, name):
                    getattr(inst, step)(rig)

    rig = rig_mod.build(scenario, attach=lambda built: each("attach", built))
    each("bind", rig)
    plant = Plant(rig, instruments["sensors"], instruments["actuators"], controllers)
    for name, ctrl in controllers.items():
        with keyed_errors(source, "controllers", name):
            ctrl.bind(rig)
            if design:
                ctrl.design(plant)
    return Assembly(rig, instruments["sensors"], instruments["actuators"], controllers)

"""Layer 4: the instrument protocol — sensors and actuators as small plugin classes.

Each kind has a validated ``Config`` (pydantic, a table of the scenario), an optional
``attach`` step that edits the MuJoCo spec before the final compile (native actuators,
sites, joint friction), a ``bind`` step against the compiled rig, and read/write at sample
instants. Instruments reach the structure only through the link interface and named joints.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from functools import partial
from typing import Annotated, Any, ClassVar, Literal

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from flexlink.beam import patch_span
from flexlink.instruments import piezo
from flexlink.instruments.electrical import ElectricalChain


class InstrumentError(ValueError):
    """A config that does not fit the built rig; ``key`` is the offending key."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


class InstrumentConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: str

    def added_structure(self, beam) -> tuple:
        """Spans and point bodies (``flexlink.beam``) the instrument adds to the bare ``beam``
        of its link (``Scenario.structure``); default: none."""
        return ()


class SensorConfig(InstrumentConfig):
    electrical: ElectricalChain = ElectricalChain()


PIEZO_PRESETS = {"BM532": piezo.BM532, "PVDF": piezo.PVDF, "MFC_P1": piezo.MFC_P1}
PiezoPreset = Literal["BM532", "PVDF", "MFC_P1"]


class PiezoLayerConfig(InstrumentConfig):
    """Config keys of a piezo layer (patch sensors and actuators): ``material`` names a preset of
    ``flexlink.instruments.piezo``; ``d31`` [C/N], ``young`` [Pa], ``thickness`` [m] and
    ``density`` [kg/m^3] override it (the first three are needed without a preset). The bonded
    layer adds its mass and bending stiffness to the link over its span (``added_structure``);
    ``mass = false`` leaves both out (the bare beam)."""

    material: PiezoPreset | None = None
    d31: float | None = None
    young: Annotated[float, Field(gt=0)] | None = None
    thickness: Annotated[float, Field(gt=0)] | None = None
    density: Annotated[float, Field(gt=0)] | None = None
    mass: bool = True

    @model_validator(mode="after")
    def _layer_given(self):
        if self.material is None and None in (self.d31, self.young, self.thickness):
            raise ValueError("give a material preset or all of d31, young and thickness")
        if self.mass and self.material is None and self.density is None:
            raise ValueError("give the layer's density (or mass = false to leave its mass and stiffness out)")
        return self

    def layer_span(self, beam, x1: float, x2: float, width: float, faces: int) -> tuple:
        """The span the layer adds to ``beam`` (``flexlink.beam.patch_span``), or none."""
        if not self.mass:
            return ()
        layer = self.layer()
        return (patch_span(x1, x2, width, layer.thickness, layer.young, layer.density,
                           beam.section.half_depth, faces),)

    def layer(self) -> piezo.PiezoMaterial:
        given = {k: getattr(self, k) for k in ("d31", "young", "thickness", "density") if getattr(self, k) is not None}
        if self.material is None:
            return piezo.PiezoMaterial(**given)
        return dataclasses.replace(PIEZO_PRESETS[self.material], **given)


def _model_joint(model, name: str):
    try:
        return model.joint(name)
    except KeyError:
        return None


class Instrument:
    Config: ClassVar[type[InstrumentConfig]] = InstrumentConfig
    kind: ClassVar[str] = ""

    def __init__(self, name: str, config: InstrumentConfig):
        self.name = name
        self.config = config

    def attach(self, rig) -> None:
        """Edit ``rig.spec`` before the final compile (default: nothing)."""

    def unit(self) -> str:
        """The unit of the instrument's samples (a sensor) or commands (an actuator), once
        bound, e.g. "rad", "m/s^2", "V"; "" where the kind does not say (third-party kinds)."""
        return ""

    def gain_unit(self, key: str, measured: str) -> str:
        """``measured`` while the volts-per-quantity gain ``key`` keeps its default 1 (the output
        is then numerically the measured quantity), "V" once the scenario gives it."""
        return "V" if key in self.config.model_fields_set else measured

    def bind(self, rig) -> None:
        """Resolve names against the compiled ``rig`` (default: nothing)."""

    # helpers shared by kinds ------------------------------------------------------------
    @staticmethod
    def link_of(rig, link: str):
        if link not in rig.links:
            raise InstrumentError("link", f"no link {link!r} (links: {', '.join(rig.links)})")
        return rig.links[link]

    @staticmethod
    def joint_unit(rig, joint: str) -> str:
        """The unit of a joint's position: "m" on a slide joint, else "rad"."""
        return "m" if rig.model.joint(joint).type == mujoco.mjtJoint.mjJNT_SLIDE else "rad"

    @staticmethod
    def joint_of(rig, joint: str) -> Any:
        """The compiled model's joint (the spec's while instruments attach)."""
        found = rig.spec.joint(joint) if rig.model is None else _model_joint(rig.model, joint)
        if found is None:
            m = rig.model
            names = [j.name for j in rig.spec.joints] if m is None else [m.joint(j).name for j in range(m.njnt)]
            names = [n for n in names if n]
            raise InstrumentError("joint", f"no joint {joint!r} (named joints: {', '.join(names[:12])}...)")
        return found

    @staticmethod
    def check_on_link(link, key: str, *xs: float) -> None:
        for x in xs:
            if not 0.0 <= x <= link.beam.length:
                raise InstrumentError(key, f"{x} m lies outside link {link.name!r} [0, {link.beam.length}] m")


class Sensor(Instrument):
    """A transducer plus its electrical chain. ``measure`` returns the transducer output (one
    value per channel); ``sample`` passes it through the chain realised at the sample rate."""

    Config: ClassVar[type[SensorConfig]] = SensorConfig
    channels: tuple[str, ...] = ("",)

    def channel_names(self) -> list[str]:
        return [self.name if not c else f"{self.name}.{c}" for c in self.channels]

    def measure(self, data: mujoco.MjData) -> float | np.ndarray:
        """The transducer output: a float for one channel, an array of the channels otherwise.
        A kind defines ``measure`` or ``reader``."""
        return self.reader(data)()

    def reader(self, data: mujoco.MjData) -> Callable[[], float | np.ndarray]:
        """``measure`` bound to ``data``, as the loop calls it at every sample instant; a kind
        may define it instead, holding the arrays of ``data`` it reads."""
        return partial(self.measure, data)

    def linear_readout(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(gain (channels,), W (channels, k), qpos addresses (k,)) where ``measure`` is
        gain * (W @ data.qpos[addresses]), so that the loop reads all such sensors of a link in
        one matrix product; None otherwise."""
        return None

    def measure_linear(self, data: mujoco.MjData) -> np.ndarray:
        """The transducer output without quantisation (an encoder's counts), for
        ``flexlink.lti``; the same as ``measure`` for every other kind."""
        return self.measure(data)

    def chain_config(self) -> ElectricalChain:
        """The electrical chain in effect (a kind may add stages, e.g. a follower's high pass)."""
        return self.config.electrical

    def realise(self, fs: float, rng: np.random.Generator) -> None:
        self._chain = self.chain_config().realise(fs, rng)

    @property
    def chain(self):
        """The electrical chain as realised for the run (``electrical.RealisedChain``)."""
        return self._chain

    def sample(self, data: mujoco.MjData):
        """One sample (a float, or an array for several channels)."""
        return self._chain(self.measure(data))

    def output_range(self) -> tuple[float, float]:
        """(min, max) of every channel's samples: the ADC's range, else unbounded."""
        adc = self.config.electrical.adc_range
        return (float(adc[0]), float(adc[1])) if adc is not None else (-np.inf, np.inf)


class Actuator(Instrument):
    """Turns a held command into generalised forces (``apply`` adds to ``qfrc``) or native
    MuJoCo controls (``apply`` writes ``data.ctrl``). Called at every sample instant."""

    # False for an actuator that only writes data.ctrl: the loop then skips the qfrc buffer
    adds_qfrc: ClassVar[bool] = True

    def apply(self, data: mujoco.MjData, command: float, qfrc: np.ndarray) -> None:
        """Act with ``command`` on ``data``. A kind defines ``apply`` or ``writer``."""
        self.writer(data, qfrc)(command)

    def writer(self, data: mujoco.MjData, qfrc: np.ndarray) -> Callable[[float], None]:
        """``apply`` bound to ``data`` and ``qfrc``, as the loop calls it at every sample instant
        (a fresh amplifier at rest, ``amplifier`` of the config, between command and ``apply``);
        a kind may define it instead, holding the arrays of ``data`` it writes."""
        amplifier = getattr(self.config, "amplifier", None)
        if amplifier is None or amplifier.neutral:
            return lambda command: self.apply(data, command, qfrc)
        amplify = amplifier.realise()
        return lambda command: self.apply(data, amplify(data.time, command), qfrc)

    def command_range(self) -> tuple[float, float]:
        """(min, max) of the commands that act: beyond it the actuator saturates (default:
        unbounded)."""
        return (-np.inf, np.inf)

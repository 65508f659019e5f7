"""Built-in actuator kinds: the hub motor, a joint force, piezo patches and a point exciter."""

from __future__ import annotations

import math
from functools import partial
from typing import Annotated, Literal

import mujoco
import numpy as np
from pydantic import Field, field_validator

from flexlink.beam import Rectangle
from flexlink.instruments import piezo
from flexlink.instruments.electrical import Amplifier
from flexlink.instruments.base import Actuator, InstrumentConfig, InstrumentError, PiezoLayerConfig

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
# Stick phase of Coulomb friction: MuJoCo's frictionloss is a soft constraint that creeps at
# v ~ (1 - d) (t_c / 2) tau / I under a torque tau below the break-away level (impedance d, time
# constant t_c). d = 0.9999 and the shortest stable t_c = 2 dt make that ~1e-4 dt tau / I
# instead of ~1e-3 s tau / I with the defaults (d = 0.9, t_c = 0.02 s).
STICK_IMPEDANCE = [0.9999, 0.9999, 0.001, 0.5, 2.0]


def saturate(value: float, limit: float | None) -> float:
    """value clipped to [-limit, limit] (unchanged when limit is None)."""
    return value if limit is None else min(max(value, -limit), limit)


class MotorConfig(InstrumentConfig):
    """Hub DC motor behind a gear of ratio N. ``command = "torque"`` takes the motor torque
    tau_m [N m], ``"current"`` the armature current i [A] (tau_m = K_t i); the joint receives
    N tau_m. ``torque_limit`` (motor side, e.g. the hub-angle paper's 3.54 N m stall torque) and
    ``current_limit`` saturate the command. The rotor inertia J_r appears at the joint as
    N^2 J_r (reflected inertia); viscous and Coulomb friction act at the output (joint) side,
    e.g. Mohamed 2005's high-friction 50:1 harmonic drive. With ``current_bandwidth_hz`` f_c the
    torque follows the command through the first-order lag 1 / (1 + s / (2 pi f_c)) of the
    current loop."""

    kind: Literal["motor"] = "motor"
    joint: str
    command: Literal["torque", "current"] = "torque"
    torque_constant: Positive = 1.0
    gear_ratio: Positive = 1.0
    rotor_inertia: NonNegative = 0.0
    torque_limit: Positive | None = None
    current_limit: Positive | None = None
    viscous_friction: NonNegative = 0.0
    coulomb_friction: NonNegative = 0.0
    current_bandwidth_hz: Positive | None = None

    @field_validator("current_limit")
    @classmethod
    def _current_command(cls, value, info):
        if value is not None and info.data.get("command") != "current":
            raise ValueError("current_limit needs command = 'current'")
        return value


class Motor(Actuator):
    """A native MuJoCo joint actuator (gear N, or N K_t for a current command; ctrlrange from
    the limits; exact first-order filter dynamics for the current loop) plus joint armature,
    damping and frictionloss."""

    Config = MotorConfig
    adds_qfrc = False

    def unit(self):
        return "A" if self.config.command == "current" else "N m"

    def attach(self, rig):
        c = self.config
        joint = rig.spec.joint(c.joint)
        if joint is None:
            self.joint_of(rig, c.joint)  # raises, listing the joints
        joint.armature += c.gear_ratio**2 * c.rotor_inertia
        joint.damping[0] += c.viscous_friction
        if c.coulomb_friction:
            joint.frictionloss += c.coulomb_friction
            # a time constant below any timestep: MuJoCo's refsafe raises it to 2 dt, the
            # stiffest stable value, whatever dt the rig then chooses
            joint.solref_friction = [1e-9, 1.0]
            joint.solimp_friction = STICK_IMPEDANCE
        per_unit = c.torque_constant if c.command == "current" else 1.0  # motor torque per command unit
        act = rig.spec.add_actuator(name=f"{self.name}_motor", target=c.joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gear[0] = c.gear_ratio * per_unit
        low, high = self.command_range()
        if math.isfinite(high):
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [low, high]
        if c.current_bandwidth_hz:
            act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
            act.dynprm[0] = 1.0 / (2 * math.pi * c.current_bandwidth_hz)

    def bind(self, rig):
        self._id = rig.model.actuator(f"{self.name}_motor").id

    def writer(self, data, qfrc):
        return partial(memoryview(data.ctrl).__setitem__, self._id)  # a float, faster than numpy

    def command_range(self):
        c = self.config
        per_unit = c.torque_constant if c.command == "current" else 1.0
        limits = [lim for lim in (c.current_limit, c.torque_limit and c.torque_limit / per_unit) if lim]
        return (-min(limits), min(limits)) if limits else super().command_range()


class JointForceConfig(InstrumentConfig):
    """Force [N] or torque [N m] on a slide or hinge joint, e.g. a prismatic slider servo,
    saturated at +-``limit``."""

    kind: Literal["joint_force"] = "joint_force"
    joint: str
    limit: Positive | None = None
    amplifier: Amplifier = Amplifier()


class JointForce(Actuator):
    Config = JointForceConfig

    def bind(self, rig):
        self._dof = self.joint_of(rig, self.config.joint).dofadr[0]
        self._unit = "N" if self.joint_unit(rig, self.config.joint) == "m" else "N m"

    def unit(self):
        return self._unit

    def apply(self, data, command, qfrc):
        qfrc[self._dof] += saturate(command, self.config.limit)

    def command_range(self):
        limit = self.config.limit
        return (-limit, limit) if limit else super().command_range()


class PZTActuatorConfig(PiezoLayerConfig):
    """Piezo patch (``faces = "both"``: a pair wired to bend, ``"one"``: a single patch) of
    ``width`` b_p bonded over [x1, x2] on ``link``, its layer given by ``material`` (BM532 of
    the 3-PRR paper, MFC_P1 of the tube paper) and/or ``d31``, ``young``, ``thickness``. The command is the
    amplifier input [V]; the patch sees V = ``gain`` x command (the 3-PRR paper: SS08 amplifier, gain
    30), clipped to ``voltage_limits`` (min, max) [V] (e.g. the tube paper's MFC: [-500, 1500]),
    after the ``amplifier``'s dynamics (``electrical.Amplifier``, on the command);
    ``model`` picks the patch-beam coupling of ``piezo.patch_moment_per_volt``."""

    kind: Literal["pzt_actuator"] = "pzt_actuator"
    link: str
    x1: NonNegative
    x2: Positive
    width: Positive
    faces: Literal["both", "one"] = "both"
    model: Literal["euler_bernoulli", "pin_force"] = "euler_bernoulli"
    gain: float = 30.0
    voltage_limits: tuple[float, float] | None = None
    amplifier: Amplifier = Amplifier()

    def added_structure(self, beam):
        return self.layer_span(beam, self.x1, self.x2, self.width, 2 if self.faces == "both" else 1)

    @field_validator("x2")
    @classmethod
    def _after_x1(cls, x2, info):
        if "x1" in info.data and not x2 > info.data["x1"]:
            raise ValueError(f"the patch needs x1 < x2, got x1 = {info.data['x1']}, x2 = {x2}")
        return x2

    @field_validator("voltage_limits")
    @classmethod
    def _ordered(cls, pair):
        if pair is not None and not pair[0] < pair[1]:
            raise ValueError(f"voltage_limits must be (min, max) with min < max, got {list(pair)}")
        return pair


class PZTActuator(Actuator):
    """Bending moment M = (M/V) V_patch on [x1, x2], applied as the link's moment pair.

    M/V is the default Euler-Bernoulli (consistent-strain) model of Crawley & Anderson (1990):
    unlike the pin-force model it keeps the bending stiffness the patches add under them, which
    matters for thick patches on thin beams (BM532's 0.254 mm on Mohamed 2005's 1 mm steel strip).
    M/V is the moment that gives the bare beam (EI_b) the induced curvature; where the built
    link carries the patches' stiffness (``added_structure``), the moment is scaled by the
    link's mean EI over [x1, x2] / EI_b (the harmonic mean, (x2 - x1) / int dx / EI), so that the stiffened section takes the same curvature
    (for a pair, M = 2 E_p S1 Lambda, Crawley & Anderson's induced moment)."""

    Config = PZTActuatorConfig

    def unit(self):
        return "V"

    def bind(self, rig):
        c = self.config
        self._link = self.link_of(rig, c.link)
        self.check_on_link(self._link, "x1", c.x1)
        self.check_on_link(self._link, "x2", c.x2)
        beam = self._link.beam
        if isinstance(beam.section, Rectangle) and c.width > beam.section.width:
            raise InstrumentError("width", f"patch width {c.width} m exceeds the beam width {beam.section.width} m")
        patch = piezo.PiezoPatch(c.layer(), c.x1, c.x2, c.width)
        stiffening = 1.0 if beam.uniform else (c.x2 - c.x1) / (beam.compliance(c.x1, c.x2) * beam.EI)
        self.moment_per_volt = piezo.patch_moment_per_volt(beam, patch, c.faces, c.model) * stiffening
        self._add_moment = self._link.moment_pair_operator(c.x1, c.x2)

    def patch_voltage(self, command: float) -> float:
        v = self.config.gain * command
        limits = self.config.voltage_limits
        return v if limits is None else min(max(v, limits[0]), limits[1])

    def command_range(self):
        limits, gain = self.config.voltage_limits, self.config.gain
        if limits is None or gain == 0:
            return super().command_range()
        return tuple(sorted((limits[0] / gain, limits[1] / gain)))

    def apply(self, data, command, qfrc):
        self._add_moment(data, self.moment_per_volt * self.patch_voltage(command), qfrc)


class ExciterConfig(InstrumentConfig):
    """Shaker or force actuator: a transverse point force F = ``gain`` x command [N] at
    material x on ``link`` (gain 1 for a force command; the amplifier and force constant
    [N/V] for a voltage command), saturated at +-``force_limit``."""

    kind: Literal["exciter"] = "exciter"
    link: str
    x: NonNegative
    gain: float = 1.0
    force_limit: Positive | None = None
    amplifier: Amplifier = Amplifier()


class Exciter(Actuator):
    """The force acts along the root frame's y axis (transverse to the undeformed link, in its
    bending plane) at the probe sites of the material point, through ``mj_applyFT``. Point
    and direction are those of the sample instant and are held with the force."""

    Config = ExciterConfig

    def unit(self):
        return self.gain_unit("gain", "N")

    def attach(self, rig):
        c = self.config
        link = self.link_of(rig, c.link)
        self.check_on_link(link, "x", c.x)
        try:
            self._probes = link.attach_probe(rig.spec, c.x, f"{self.name}_exciter")
        except NotImplementedError as exc:
            raise InstrumentError("link", str(exc)) from None

    def bind(self, rig):
        self._model = rig.model
        self._root = self.link_of(rig, self.config.link).root_id
        self._sites = [(rig.model.site(p.site).id, p.weight) for p in self._probes]
        self._bodies = [int(rig.model.site_bodyid[site]) for site, _ in self._sites]
        self._torque = np.zeros(3)

    def command_range(self):
        c = self.config
        if c.force_limit is None or c.gain == 0:
            return super().command_range()
        return (-c.force_limit / abs(c.gain), c.force_limit / abs(c.gain))

    def apply(self, data, command, qfrc):
        force = saturate(self.config.gain * command, self.config.force_limit)
        direction = data.xmat[self._root].reshape(3, 3)[:, 1]
        for (site, weight), body in zip(self._sites, self._bodies):
            mujoco.mj_applyFT(self._model, data, weight * force * direction, self._torque, data.site_xpos[site],
                              body, qfrc)

"""Built-in actuator kinds."""

from __future__ import annotations

import math
from typing import Annotated, Literal

import mujoco
from pydantic import Field, model_validator

from flexlink.instruments.base import Actuator, InstrumentConfig
from flexlink.registry import ACTUATORS

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class MotorConfig(InstrumentConfig):
    """Hub DC motor behind a gear of ratio N. ``command = "torque"`` takes the motor torque
    [N m], ``"current"`` the armature current [A] (torque = K_t i). Output torque = N x motor
    torque. The rotor inertia J_r appears at the joint as N^2 J_r (reflected inertia); viscous
    and Coulomb friction and the torque limit are given at the output (joint) side. With
    ``current_bandwidth_hz`` the torque follows the command through a first-order lag (the
    current loop)."""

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

    @model_validator(mode="after")
    def _limits(self):
        if self.current_limit is not None and self.command != "current":
            raise ValueError("current_limit needs command = 'current'")
        return self


@ACTUATORS.register("motor")
class Motor(Actuator):
    """A native MuJoCo joint actuator (gear = N or N K_t, ctrlrange from the limits, optional
    exact first-order filter dynamics) plus joint armature, damping and frictionloss."""

    Config = MotorConfig

    def attach(self, rig):
        c = self.config
        try:
            joint = rig.spec.joint(c.joint)
        except Exception:  # noqa: BLE001 - MjSpec raises a plain error for unknown names
            joint = None
        if joint is None:
            self.joint_of(rig, c.joint)  # raises with the list of joints
        joint.armature += c.gear_ratio**2 * c.rotor_inertia
        joint.damping[0] += c.viscous_friction
        joint.frictionloss += c.coulomb_friction
        gear = c.gear_ratio * (c.torque_constant if c.command == "current" else 1.0)
        act = rig.spec.add_actuator(name=f"{self.name}_motor", target=c.joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gear[0] = gear
        limits = [lim for lim in (c.current_limit, c.torque_limit and c.torque_limit / gear) if lim]
        if limits:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [-min(limits), min(limits)]
        if c.current_bandwidth_hz:
            act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
            act.dynprm[0] = 1.0 / (2 * math.pi * c.current_bandwidth_hz)
            act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            act.gainprm[0] = 1.0

    def bind(self, rig):
        self._id = rig.model.actuator(f"{self.name}_motor").id

    def apply(self, data, command, qfrc):
        data.ctrl[self._id] = command


class JointForceConfig(InstrumentConfig):
    """Force [N] or torque [N m] on a slide or hinge joint, e.g. a prismatic slider servo."""

    kind: Literal["joint_force"] = "joint_force"
    joint: str
    limit: Positive | None = None


@ACTUATORS.register("joint_force")
class JointForce(Actuator):
    Config = JointForceConfig

    def bind(self, rig):
        self._dof = self.joint_of(rig, self.config.joint).dofadr[0]

    def apply(self, data, command, qfrc):
        limit = self.config.limit
        qfrc[self._dof] += command if limit is None else max(-limit, min(limit, command))

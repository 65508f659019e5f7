"""Strain feedback: a hub torque from a strain gauge, added on the bus to the joint's PD.

``strain_feedback`` (Mohamed 2005 section 3.3, eq. 14): the PD's
U = K_p (R - theta) - K_v theta_dot - K_s d^2v/dx^2 is the sum of the ``pid`` controller and
this one, u = -K_s s on the same actuator, s the gauge signal (the gauge at 4.5 cm from the hub:
V_s proportional to the curvature, eq. 1). The two controllers drive one actuator and the bus
adds their commands.

``strain_rate_feedback``: u = -K_s ds/dt, with ds/dt the backward difference of s at the
controller rate, optionally through a first-order low-pass (``rate_lowpass_hz``, discretised
exactly: y_k = y_k-1 + (1 - exp(-2 pi f_c dt)) (x_k - y_k-1)) to tame the differentiated noise
(the 3-PRR paper's strain-rate loops).

``StrainLoop.root_locus_gain`` chooses K_s where the paper gives none: the gain at which the linearised
closed loop (the PD and this law on the rig at qpos0, Coulomb friction left out, every other
dof of the link free) gives its least-damped flexible mode, the first, the largest damping
ratio: the root-locus design the paper uses for its PD (section 3.1), carried to the strain
loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

import mujoco
import numpy as np
from pydantic import Field
from scipy.optimize import minimize_scalar

from flexlink import lti, modal
from flexlink.controllers.base import Controller, ControllerConfig

class StrainFeedbackConfig(ControllerConfig):
    kind: Literal["strain_feedback"] = "strain_feedback"
    gain: float  # K_s [command per unit of the strain signal]
    outputs: Annotated[list[str], Field(min_length=1, max_length=1)]


class StrainFeedback(Controller):
    Config = StrainFeedbackConfig
    input_ports = ("strain",)

    def step(self, t, inputs):
        return np.array([-self.config.gain * inputs[0]])


class StrainRateFeedbackConfig(ControllerConfig):
    kind: Literal["strain_rate_feedback"] = "strain_rate_feedback"
    gain: float  # K_s [command per unit of the strain signal per second]
    rate_lowpass_hz: Annotated[float, Field(gt=0)] | None = None
    outputs: Annotated[list[str], Field(min_length=1, max_length=1)]


class StrainRateFeedback(Controller):
    Config = StrainRateFeedbackConfig
    input_ports = ("strain",)

    def reset(self) -> None:
        self.previous: float | None = None
        self.rate = 0.0
        fc = self.config.rate_lowpass_hz
        self.blend = 1.0 if fc is None else 1.0 - math.exp(-2.0 * math.pi * fc * self.dt)

    def signal_names(self) -> list[str]:
        return ["strain_rate"]

    def step(self, t, inputs):
        s = float(inputs[0])
        raw = 0.0 if self.previous is None else (s - self.previous) / self.dt
        self.previous = s
        self.rate += self.blend * (raw - self.rate)
        return np.array([-self.config.gain * self.rate, self.rate])


# ---- design -----------------------------------------------------------------------------------
# central-difference step of the sensors' linearisation [rad, m, rad/s]: many counts of an
# encoder (a quantised transducer: 0.3 % at Mohamed 2005's 0.0018 deg), and small enough that a
# geometric nonlinearity errs by ~ step^2 / 6
LINEAR_STEP = 1e-2


def _sensor_row(exp, channel: str, dofs: np.ndarray) -> np.ndarray:
    """d(channel)/d[q, v] on ``dofs`` at qpos0 at rest, by central differences of
    ``LINEAR_STEP`` (``lti.differentiate``) of the transducer (``Sensor.measure``, before the
    electrical chain)."""
    sensor = next((s for s in exp.sensors.values() if channel in s.channel_names()), None)
    if sensor is None:
        raise ValueError(f"{channel!r} is not a sensor channel: the design linearises transducers")
    k = sensor.channel_names().index(channel)
    row, _ = lti.differentiate(exp.rig.model, lambda data: np.atleast_1d(sensor.measure(data))[k : k + 1],
                               LINEAR_STEP, dofs, disable=0)
    return row[0]


def _actuator_column(exp, actuator: str) -> np.ndarray:
    """Generalised force per unit command of ``actuator`` at qpos0 (all dofs), its command
    range not clamped (the linearisation's slope)."""
    model = exp.rig.model
    data = mujoco.MjData(model)
    qfrc = np.zeros(model.nv)
    mujoco.mj_forward(model, data)
    exp.actuators[actuator].apply(data, 1.0, qfrc)
    flags = model.opt.disableflags
    model.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL
    try:
        mujoco.mj_fwdActuation(model, data)
    finally:
        model.opt.disableflags = flags
    return data.qfrc_actuator + qfrc


@dataclass
class StrainLoop:
    """The linearised loop x' = (A - f (k_pd + K_s k_s)^T) x of a ``pid`` controller and a
    strain law u = -K_s s on the actuator it drives, x = [q, v] over the actuated joint and the
    links' dofs at qpos0 (Coulomb friction left out, as ``modal.linearise`` does)."""

    A: np.ndarray
    forcing: np.ndarray
    pd_row: np.ndarray
    strain_row: np.ndarray

    @classmethod
    def of(cls, exp, pd: str, strain_channel: str) -> StrainLoop:
        ctl = exp.controllers[pd]
        column = _actuator_column(exp, ctl.config.outputs[0])
        links = [link.dofs for link in exp.rig.links.values()]
        dofs = np.unique(np.concatenate([np.flatnonzero(column), *links]))
        lin = modal.linearise(exp.rig.model, dofs)
        n = len(dofs)
        minv = np.linalg.inv(lin.M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ lin.K, -minv @ lin.C]])
        forcing = np.concatenate([np.zeros(n), minv @ column[dofs]])
        measured = _sensor_row(exp, ctl.inputs[0], dofs)
        rate = _sensor_row(exp, ctl.inputs[1], dofs) if len(ctl.inputs) > 1 else np.concatenate([np.zeros(n), measured[:n]])
        return cls(A, forcing, ctl.config.kp * measured + ctl.config.kd * rate, _sensor_row(exp, strain_channel, dofs))

    def poles(self, gain: float) -> np.ndarray:
        return np.linalg.eigvals(self.A - np.outer(self.forcing, self.pd_row + gain * self.strain_row))

    def first_mode(self, gain: float) -> complex:
        """The oscillatory pole of lowest frequency (upper half plane)."""
        p = self.poles(gain)
        upper = p[p.imag > 1e-6]
        return upper[np.argmin(np.abs(upper))]

    def root_locus_gain(self, bounds: tuple[float, float] = (-1.0, 1.0)) -> tuple[float, float]:
        """(K_s, zeta_1): the gain within ``bounds`` that gives the first flexible mode its
        largest damping ratio, and that ratio."""
        res = minimize_scalar(lambda g: -float(lti.modes(self.first_mode(g))[1]), bounds=bounds,
                              method="bounded", options={"xatol": 1e-5})
        return float(res.x), -float(res.fun)


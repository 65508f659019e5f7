"""Estimators of a link's flexible states (the LSM paper, "One-Link Case" and "Two-Link Case").

The design model is the rig linearised (``flexlink.lti.jacobians``) between actuator commands
and sensor channels, truncated to a link's first elastic modes in second-order form (the LSM paper
eqs. 8-9 and 13: q_i'' + 2 zeta_i omega_i q_i' + omega_i^2 q_i = b_i u, "no rigid body
dynamics"; with ``rigid_body`` the linearisation's rigid-body modes are kept as well, free
double integrators, so joint resolvers can be measured: the "Two-Link Case" design on "two
strain gauges and ... the shoulder and elbow resolvers"), its elastic states expressed as the
link's modal coordinates q_i = (1 / omega_i^2) int EI phi_i'' w'' dx of the analytic modes
(``Link.modal_operator``, what the recording and the ``modal_coordinate`` sensor show), then
discretised with a zero-order hold at the estimator's rate. The steady-state
Kalman filter (``control.dlqe``) treats the commands' disturbances (std ``process_std`` per
input) as process noise and the sensor noise (std ``measurement_std`` per channel) as
measurement noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Literal

import control
import numpy as np
from pydantic import Field

from flexlink import lti
from flexlink.link_modes import analytic_modes
from flexlink.controllers.base import Controller, ControllerConfig

ELASTIC_HZ = 1e-3  # modes of the linearisation below this are rigid-body modes


def modal_model(experiment, link: str, inputs: Sequence[str], outputs: Sequence[str], modes: int = 2,
                state=None, rigid_body: bool = False) -> control.StateSpace:
    """Continuous model with states [q_1..q_n, q_1'..q_n'] of ``link``'s first ``modes``
    analytic modal coordinates, truncated to the rig's first ``modes`` elastic modes at the
    operating point (``lti.operating_point``; e.g. the LSM at a 70 deg elbow), the sensor
    channels ``outputs`` through their electrical gains (unfiltered channels only: offset,
    noise and quantisation are left out as in ``lti.linearize``). Outputs are ``outputs`` followed by
    ``<link>:q<i>``. With ``rigid_body`` the rig's rigid-body modes (below ``ELASTIC_HZ``) follow
    the q_i as states ``<link>:rigid<j>`` (their modal coordinates, without stiffness), their
    rates after the q_i'."""
    if link not in experiment.rig.links:
        raise lti.LinearizationError(f"no link {link!r} (links: {', '.join(experiment.rig.links)})")
    rig = experiment.rig
    project = rig.links[link].modal_operator(analytic_modes(rig, link, modes))
    channels = [lti.channel(experiment, o) for o in outputs]
    for name, (sensor, _) in zip(outputs, channels):
        chain = sensor.chain_config()
        if chain.highpass_hz is not None or chain.lowpass_hz is not None:
            raise lti.LinearizationError(f"outputs: channel {name!r} is filtered; the modal model takes its gain only")
    readers = [lambda d, s=s, k=k: s.chain_config().gain * np.atleast_1d(s.measure_linear(d))[k]
               for s, k in channels]
    readers.append(project)
    A, B, C, D = lti.jacobians(experiment, inputs, readers, state)
    nv = rig.model.nv
    if rig.model.na:
        raise lti.LinearizationError("modal_model: actuators with their own dynamics (current loops) "
                                     "are not part of the second-order modal model")
    Aq, Av, Bv = A[nv:, :nv], A[nv:, nv:], B[nv:]
    w2, Phi = np.linalg.eig(-Aq)  # M^-1 K phi = omega^2 phi
    w2, Phi = w2.real, Phi.real
    order = np.argsort(w2)
    w2, Phi = w2[order], Phi[:, order]
    elastic = np.flatnonzero(w2 > (2 * np.pi * ELASTIC_HZ) ** 2)[:modes]
    if len(elastic) < modes:
        raise lti.LinearizationError(f"the linearisation has only {len(elastic)} elastic modes")
    rigid = np.flatnonzero(w2 <= (2 * np.pi * ELASTIC_HZ) ** 2) if rigid_body else np.array([], dtype=int)
    kept = np.concatenate([elastic, rigid])
    left = np.linalg.inv(Phi)[kept]  # modal coordinates eta = left q
    Phi_s = Phi[:, kept]
    omega2 = np.diag(np.concatenate([w2[elastic], np.zeros(len(rigid))]))
    damping = left @ Av @ Phi_s  # diagonal for modal dampers designed at this configuration
    b = left @ Bv
    Cq, Cv = C[:, :nv] @ Phi_s, C[:, nv : 2 * nv] @ Phi_s
    # states: the analytic modal coordinates q = Q eta, then the rigid-body modes' own
    Q = np.vstack([Cq[len(outputs):], np.eye(len(kept))[modes:]])
    Qi = np.linalg.inv(Q)
    n = len(kept)
    A_m = np.block([[np.zeros((n, n)), np.eye(n)], [-Q @ omega2 @ Qi, Q @ damping @ Qi]])
    B_m = np.vstack([np.zeros((n, len(inputs))), Q @ b])
    C_m = np.hstack([Cq @ Qi, Cv @ Qi])
    names = [f"{link}:q{i + 1}" for i in range(modes)] + [f"{link}:rigid{j + 1}" for j in range(len(rigid))]
    return control.ss(A_m, B_m, C_m, D, inputs=list(inputs), outputs=list(outputs) + names[:modes],
                      states=names + [f"{n}_rate" for n in names])


@dataclass
class KalmanDesign:
    """Steady-state Kalman filter of a discrete model (A, B, C, D at ``rate``): predictor gain L
    (x_e[k+1] = A x_e + B u + L (y - C x_e - D u), ``control.dlqe``) and the measurement update
    M = P C^T (C P C^T + R)^-1 of the current estimate x[k|k] = x_e + M (y - C x_e - D u),
    with L = A M."""

    model: control.StateSpace
    L: np.ndarray
    M: np.ndarray
    P: np.ndarray
    poles: np.ndarray


def kalman_design(model: control.StateSpace, rate: float, process_std: Sequence[float],
                  measurement_std: Sequence[float], measured: int | None = None) -> KalmanDesign:
    """Discretise ``model`` (ZOH at ``rate``) and design the filter on its first ``measured``
    outputs (default: all), process noise entering with the inputs."""
    sysd = lti.discretize(model, rate)
    n_y = sysd.noutputs if measured is None else measured
    A, B, C, D = sysd.A, sysd.B, sysd.C[:n_y], sysd.D[:n_y]
    QN = np.diag(np.asarray(process_std, dtype=float) ** 2)
    RN = np.diag(np.asarray(measurement_std, dtype=float) ** 2)
    if QN.shape != (B.shape[1],) * 2 or RN.shape != (n_y,) * 2:
        raise ValueError(f"need {B.shape[1]} process and {n_y} measurement noise levels")
    L, P, poles = control.dlqe(A, B, C, QN, RN)
    M = P @ C.T @ np.linalg.inv(C @ P @ C.T + RN)
    measured_sys = control.ss(A, B, C, D, sysd.dt, inputs=sysd.input_labels,
                              outputs=sysd.output_labels[:n_y], states=sysd.state_labels)
    return KalmanDesign(measured_sys, np.asarray(L), M, np.asarray(P), np.asarray(poles))


class KalmanFilter:
    """The current estimate x[k|k] of a ``KalmanDesign``, one sample at a time."""

    def __init__(self, design: KalmanDesign):
        self.design = design
        self.reset()

    def reset(self) -> None:
        self.x_pred = np.zeros(self.design.model.nstates)

    def step(self, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Update with the measurements y[k] (taken with the command u[k] held over the
        coming sample) and return x[k|k]; then predict x[k+1|k]."""
        sys = self.design.model
        innovation = y - sys.C @ self.x_pred - sys.D @ u
        x = self.x_pred + self.design.M @ innovation
        self.x_pred = sys.A @ x + sys.B @ u
        return x


class LQEConfig(ControllerConfig):
    """The LSM paper's LQE as a signal-only controller. ``inputs``: the bus slots of the commands of
    ``actuators`` (e.g. ``elbow_pd.elbow_drive``), in that order, then the measured sensor
    channels (e.g. the two strain gauges). The design model is linearised between ``actuators``
    and those channels at ``operating_point`` ({joint: displacement from qpos0 [rad or m]}; the
    two-link LSM at a 70 deg elbow: ``{ elbow = -0.349 }``), truncated to ``link``'s first
    ``modes`` modes; ``process_std`` [command units, one or one per actuator] and
    ``measurement_std`` [channel units, one or one per channel] are the noise levels of the
    Kalman design; ``rigid_body`` keeps the rigid-body modes as states (``modal_model``), needed
    when joint angles are among the channels. Published signals: ``q<i>`` and ``q<i>_rate``, the
    estimated modal coordinates of the link's analytic modes and their rates."""

    kind: Literal["lqe"] = "lqe"
    link: str
    modes: Annotated[int, Field(ge=1, le=10)] = 2
    actuators: Annotated[list[str], Field(min_length=1)]
    operating_point: dict[str, float] = {}
    process_std: Annotated[list[Annotated[float, Field(gt=0)]], Field(min_length=1)]
    measurement_std: Annotated[list[Annotated[float, Field(gt=0)]], Field(min_length=1)]
    rigid_body: bool = False


class LQE(Controller):
    """Steady-state Kalman filter of a link's modal coordinates (``kalman_design``), designed
    on the plant's linearisation (``Controller.design``); each step is the measurement update
    and the prediction of ``KalmanFilter``."""

    Config = LQEConfig

    def __init__(self, name, config):
        super().__init__(name, config)
        n_u = len(config.actuators)
        if len(config.inputs) <= n_u:
            raise ValueError(f"inputs: give the commands of {', '.join(config.actuators)}, then the measured channels")
        self.measured = list(config.inputs[n_u:])
        for key, values, count in (("process_std", config.process_std, n_u),
                                   ("measurement_std", config.measurement_std, len(self.measured))):
            if len(values) not in (1, count):
                raise ValueError(f"{key}: give one value or {count}")

    def signal_names(self):
        q = [f"q{i + 1}" for i in range(self.config.modes)]
        return q + [f"{n}_rate" for n in q]

    def design(self, plant):
        c = self.config
        for k, name in enumerate(c.actuators):
            if name not in plant.actuators:
                raise ValueError(f"actuators[{k}]: no actuator {name!r}")
        for k, name in enumerate(self.measured, start=len(c.actuators)):
            if name not in plant.channels:
                raise ValueError(f"inputs[{k}]: {name!r} is no sensor channel (the measured channels follow the commands)")
        model = modal_model(plant, c.link, c.actuators, self.measured, c.modes, c.operating_point or None, c.rigid_body)
        n_u, n_y = len(c.actuators), len(self.measured)
        if c.rigid_body and np.linalg.matrix_rank(np.vstack([model.A, model.C[:n_y]])) < model.nstates:
            raise ValueError("rigid_body: the rigid-body modes are not observable from the measured channels "
                             "(measure the joint angles)")  # PBH test at s = 0, the rigid-body poles
        design = kalman_design(model, c.rate, np.broadcast_to(c.process_std, n_u),
                               np.broadcast_to(c.measurement_std, n_y), measured=n_y)
        self.filter = KalmanFilter(design)
        self._n_u = n_u
        n = model.nstates // 2  # published: q_i and q_i' (the rigid-body states stay inside)
        self._published = np.r_[0 : c.modes, n : n + c.modes]

    def reset(self):
        if hasattr(self, "filter"):
            self.filter.reset()

    def step(self, t, inputs):
        return self.filter.step(inputs[: self._n_u], inputs[self._n_u :])[self._published]

"""Joint servos that track a task-space path through an arm's inverse kinematics.

``prr_circle`` (the 3-PRR paper): the 3-PRR platform centre runs a circle of ``radius`` R that starts
at the home pose, p(theta) = (R (cos theta - 1), R sin theta), platform angle 0. theta(t)
accelerates at a constant alpha to a constant rate omega, chosen from the closed-form inverse
kinematics (``flexlink.arms.prr``) so that no slider exceeds ``max_speed`` or
``max_acceleration``: with s_i'(theta), s_i''(theta) sampled around the circle,
omega = v_max / max|s'| and alpha = (a_max - max|s''| omega^2) / max|s'|, since
s_i_tt = s_i' alpha + s_i'' theta_t^2. Each slider has a PD servo on its displacement from
home, u_i = K_p (s_i_ref - s_i) + K_d (s_i_ref_t - s_i_t), limited to +-``output_limit``.
Input ports: the three slider displacements ``s1``-``s3``, then the three slider rates
``v1``-``v3``; outputs: the three slider force actuators.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from flexlink.arms.prr import PRR
from flexlink.controllers.base import Controller, ControllerConfig

Positive = Annotated[float, Field(gt=0)]
SAMPLES = 720  # points around the circle for the slider speed and acceleration bounds


class PRRCircleConfig(ControllerConfig):
    kind: Literal["prr_circle"] = "prr_circle"
    radius: Positive
    max_speed: Positive
    max_acceleration: Positive
    kp: Positive
    kd: Annotated[float, Field(ge=0)] = 0.0
    output_limit: Positive | None = None
    outputs: Annotated[list[str], Field(min_length=3, max_length=3)]


class PRRCircle(Controller):
    Config = PRRCircleConfig
    input_ports = ("s1", "s2", "s3", "v1", "v2", "v3")

    def bind(self, rig):
        if not isinstance(rig.arm, PRR):
            raise ValueError(f"prr_circle drives the sliders of a 3prr arm, not a {rig.arm.kind} arm")
        self.geometry = rig.arm.geometry
        self.home = self.geometry.home
        theta = np.linspace(0.0, 2.0 * np.pi, SAMPLES, endpoint=False)
        ds = np.array([self._rates(th, 1.0) for th in theta])
        dds = np.gradient(ds, theta, axis=0)
        c = self.config
        d1, d2 = np.abs(ds).max(), np.abs(dds).max()
        self.omega = c.max_speed / d1
        self.alpha = (c.max_acceleration - d2 * self.omega**2) / d1
        if self.alpha <= 0.0:
            raise ValueError(f"max_acceleration {c.max_acceleration:g} m/s^2 cannot hold the circle at "
                             f"max_speed {c.max_speed:g} m/s")

    def _path(self, theta: float) -> np.ndarray:
        return self.config.radius * np.array([np.cos(theta) - 1.0, np.sin(theta)])

    def _rates(self, theta: float, theta_rate: float) -> np.ndarray:
        p_rate = self.config.radius * theta_rate * np.array([-np.sin(theta), np.cos(theta)])
        return self.geometry.slider_rates(self._path(theta), 0.0, p_rate, 0.0)

    def phase(self, t: float) -> tuple[float, float]:
        """Path parameter theta(t) and its rate."""
        ramp = self.omega / self.alpha
        if t < ramp:
            return 0.5 * self.alpha * t * t, self.alpha * t
        return 0.5 * self.alpha * ramp * ramp + self.omega * (t - ramp), self.omega

    def slider_references(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Slider displacements from home and their rates at time t."""
        theta, rate = self.phase(max(t, 0.0))
        return self.geometry.sliders(self._path(theta)) - self.home, self._rates(theta, rate)

    def step(self, t, inputs):
        c = self.config
        s_ref, v_ref = self.slider_references(t)
        u = c.kp * (s_ref - inputs[:3]) + c.kd * (v_ref - inputs[3:])
        return u if c.output_limit is None else np.clip(u, -c.output_limit, c.output_limit)

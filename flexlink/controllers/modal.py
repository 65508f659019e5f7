"""Independent modal space control (IMSC) of a smart link (the 3-PRR paper): the ``imsc`` kind and
its design-time helpers.

A link carries m strain sensors (PZT patches read as V_k = K_s w''(x_k)) and p PZT actuators
(moment pairs over [x1_k, x2_k]). In mass-normalised modal coordinates eta the link obeys
eta_i'' + 2 xi_i omega_i eta_i' + omega_i^2 eta_i = f_i (the 3-PRR paper's eq. 1 with m_ii = 1), and
IMSC closes one loop per mode (eq. 5-6):

* modal filter (eq. 9-11): eta = Phi_m V_s, Phi_m = (Psi^T Psi)^-1 Psi^T / K_s with
  Psi_ki = phi_i''(x_k) -- eq. 11 prints phi, but the sensors read curvature (eq. 2), so Psi
  holds the mode shapes' curvatures;
* per-mode law f_i = -k_p^i eta_i - k_d^i eta_c,i, with the LQR gains of eq. 7-8 (or given
  rate gains k_d^i) and eta_c,i the mode's rate through the second-order compensator of eq. 14;
  f is the modal force per unit modal mass, so k_d^i [1/s] adds to 2 xi_i omega_i as in eq. 6
  whatever the modes' normalisation;
* modal synthesizer: the actuator commands u with B u = f, B_ik = K_a,k (phi_i'(x2_k) -
  phi_i'(x1_k)) the modal force per command volt of actuator k (eq. 3), u = B^+ f (least norm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

import control
import numpy as np
import scipy.linalg
from pydantic import Field, model_validator
from scipy.signal import cont2discrete

from flexlink.link_modes import analytic_modes
from flexlink.controllers.base import Controller, ControllerConfig
from flexlink.instruments import piezo


def curvature_matrix(modes, x) -> np.ndarray:
    """Psi (m, n): the modes' curvatures phi_i''(x_k) at the sensor points x_k (the 3-PRR paper's eq. 11
    with phi'' for phi, as eq. 2 needs)."""
    return modes.ddphi(np.asarray(x, dtype=float)).T


def modal_filter_matrix(psi: np.ndarray, K_s: float) -> np.ndarray:
    """Phi_m (n, m) = (Psi^T Psi)^-1 Psi^T / K_s (the 3-PRR paper's eq. 10): the least-squares modal
    coordinates of sensor voltages V = K_s Psi eta. Needs m >= n sensors that tell the modes apart."""
    psi = np.atleast_2d(np.asarray(psi, dtype=float))
    m, n = psi.shape
    if m < n or np.linalg.matrix_rank(psi) < n:
        raise ValueError(f"modal filter: {m} sensors cannot separate {n} modes (Psi has rank "
                         f"{np.linalg.matrix_rank(psi)})")
    if K_s == 0:
        raise ValueError("modal filter: K_s must be non-zero")
    return np.linalg.solve(psi.T @ psi, psi.T) / K_s


def modal_input_matrix(modes, spans, moment_per_command) -> np.ndarray:
    """B (n, p): modal force on mode i per command of actuator k, a moment pair -M at x1_k and
    +M at x2_k with M = moment_per_command_k u_k: the virtual work M (w'(x2) - w'(x1)) gives
    B_ik = moment_per_command_k (phi_i'(x2_k) - phi_i'(x1_k)) (the 3-PRR paper's eq. 3, before its
    phi'' l_a approximation)."""
    spans = np.atleast_2d(np.asarray(spans, dtype=float))
    gain = np.broadcast_to(np.asarray(moment_per_command, dtype=float), (len(spans),))
    return (modes.dphi(spans[:, 1]) - modes.dphi(spans[:, 0])) * gain


def modal_synthesizer(B: np.ndarray) -> np.ndarray:
    """S (p, n) = B^+: the least-norm actuator commands u = S f that produce the modal forces f
    on the controlled modes (needs p >= n actuators that reach every mode)."""
    B = np.atleast_2d(np.asarray(B, dtype=float))
    n, p = B.shape
    if p < n or np.linalg.matrix_rank(B) < n:
        raise ValueError(f"modal synthesizer: {p} actuators cannot drive {n} modes independently")
    return np.linalg.pinv(B)


def lqr_gains(omega: float, zeta: float, beta: float) -> tuple[float, float]:
    """(k_p, k_d) of f = -k_p eta - k_d eta' minimising the 3-PRR paper's eq. 7,
    J = int (omega^2 eta^2 + eta'^2) + beta f^2 dt, for eta'' + 2 zeta omega eta' + omega^2 eta = f:
    ``control.lqr`` on the mode's state (eta, eta'); eq. 8 is its closed form."""
    if not beta > 0:
        raise ValueError(f"LQR weight beta must be > 0, got {beta}")
    A = np.array([[0.0, 1.0], [-omega**2, -2.0 * zeta * omega]])
    K, _, _ = control.lqr(A, np.array([[0.0], [1.0]]), np.diag([omega**2, 1.0]), np.array([[beta]]))
    return float(K[0, 0]), float(K[0, 1])


def srf_compensator(omega_c: float, zeta_c: float, rate: float, c2: float = 1.0):
    """Discrete state space (A, B, C, D) at ``rate`` [Hz] of the compensator of the 3-PRR paper's eq. 14,
    eta_c'' + 2 zeta_c omega_c eta_c' + omega_c^2 eta_c = c2 omega_c^2 eta_s', from the modal
    coordinate eta_s to eta_c: C(s) = c2 omega_c^2 s / (s^2 + 2 zeta_c omega_c s + omega_c^2),
    a rate estimate (c2 eta_s' well below omega_c, eq. 18) that rolls off above it. State
    (z, z') with z'' + 2 zeta_c omega_c z' + omega_c^2 z = c2 omega_c^2 eta_s, so eta_c = z'.
    Tustin's rule prewarped at omega_c: the digital resonance stays at omega_c (unwarped, a
    compensator near the Nyquist frequency would slide down onto the mode it serves)."""
    T = 1.0 / rate
    if not 0 < omega_c < math.pi * rate:
        raise ValueError(f"compensator frequency {omega_c / (2 * math.pi):.4g} Hz must lie below the "
                         f"Nyquist frequency {rate / 2:.4g} Hz")
    w = 2.0 / T * math.tan(omega_c * T / 2.0)
    A = np.array([[0.0, 1.0], [-(w**2), -2.0 * zeta_c * w]])
    B = np.array([[0.0], [c2 * w**2]])
    C = np.array([[0.0, 1.0]])
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, C, np.zeros((1, 1))), T, method="bilinear")
    return Ad, Bd, Cd, Dd


@dataclass(frozen=True)
class ModalPlant:
    """The design model of a smart link (the 3-PRR paper's eq. 1-4): N modes eta'' + 2 zeta omega eta' +
    omega^2 eta = B u, sensors V = K_s Psi eta (m, N); the first ``controlled`` modes are the
    filter's and the synthesizer's, the rest the residual modes that spill over."""

    omega: np.ndarray
    zeta: np.ndarray
    psi: np.ndarray
    B: np.ndarray
    K_s: float
    controlled: int

    def sampled(self, rate: float):
        """(A, B, C) of the plant held by a ZOH at ``rate``, state (eta, eta')."""
        n = len(self.omega)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.diag(self.omega**2), -np.diag(2 * self.zeta * self.omega)]])
        B = np.vstack([np.zeros_like(self.B), self.B])
        C = np.hstack([self.K_s * self.psi, np.zeros_like(self.psi)])
        Ad, Bd, Cd, _, _ = cont2discrete((A, B, C, np.zeros((len(C), B.shape[1]))), 1.0 / rate, method="zoh")
        return Ad, Bd, Cd


def imsc_closed_loop(plant: ModalPlant, rate: float, compensators, kp, kd) -> np.ndarray:
    """State matrix of the sampled plant under IMSC: eta_hat = Phi_m V (filter on the controlled
    modes' Psi), eta_c,i from ``compensators`` (``srf_compensator``), u = S (-kp eta_hat -
    kd eta_c) (synthesizer on their B). Spectral radius < 1: stable, spillover included."""
    n = plant.controlled
    Ap, Bp, Cp = plant.sampled(rate)
    phi_m = modal_filter_matrix(plant.psi[:, :n], plant.K_s)
    S = modal_synthesizer(plant.B[:n])
    Ac = scipy.linalg.block_diag(*[c[0] for c in compensators])
    Bc = scipy.linalg.block_diag(*[c[1] for c in compensators])
    Cc = scipy.linalg.block_diag(*[c[2] for c in compensators])
    Dc = np.diag([c[3][0, 0] for c in compensators])
    estimate = phi_m @ Cp  # eta_hat = estimate x
    kp, kd = np.diag(np.asarray(kp, dtype=float)), np.diag(np.asarray(kd, dtype=float))
    u_x = -S @ (kp + kd @ Dc) @ estimate
    u_c = -S @ kd @ Cc
    return np.block([[Ap + Bp @ u_x, Bp @ u_c], [Bc @ estimate, Ac]])


def margin_beta(plant: ModalPlant, rate: float, compensators, law: str, margin_db: float) -> float:
    """The LQR weight beta of eq. 7 whose gains (``lqr_gains`` on the controlled modes) keep the
    sampled closed loop (``imsc_closed_loop``, residual modes included) stable up to a gain
    factor 10^(margin_db / 20): the largest gains with that gain margin on the design model.
    Bisection on log beta; the gains grow as beta falls."""
    factor = 10.0 ** (margin_db / 20.0)
    n = plant.controlled

    def stable(beta: float) -> bool:
        gains = np.array([lqr_gains(w, z, beta) for w, z in zip(plant.omega[:n], plant.zeta[:n])])
        kp = gains[:, 0] if law == "lqr" else np.zeros(n)
        loop = imsc_closed_loop(plant, rate, compensators, factor * kp, factor * gains[:, 1])
        return bool(np.max(np.abs(np.linalg.eigvals(loop))) < 1.0)

    lo, hi = -12.0, 4.0  # log10 beta: unstable at lo (huge gains), stable at hi
    if stable(10.0**lo) or not stable(10.0**hi):
        raise ValueError("margin_beta: no weight between 1e-12 and 1e4 meets the gain margin")
    while hi - lo > 1e-4:  # 0.02 % in beta
        mid = (lo + hi) / 2.0
        lo, hi = (lo, mid) if stable(10.0**mid) else (mid, hi)
    return 10.0**hi


def patch_sensor_gain(config, beam) -> float:
    """K_s [V m] of a PZT patch sensor (``pzt_patch`` config): its voltage per unit curvature at
    the patch, V = K_s w'' (``piezo.patch_sensor_voltage`` with slope change (x2 - x1) w''), times
    its electrical chain's gain: the sensitivity a designer takes from the datasheet values."""
    patch = piezo.PiezoPatch(config.layer(), config.x1, config.x2, config.width, config.total_capacitance)
    volts = piezo.patch_sensor_voltage(patch, config.signed_z(beam), 0.0, config.x2 - config.x1)
    return float(volts) * config.electrical.gain


def actuator_moment_per_command(config, beam) -> float:
    """Bending moment [N m] per command volt of a ``pzt_actuator`` config: amplifier gain times
    ``piezo.patch_moment_per_volt`` (voltage limits left out)."""
    patch = piezo.PiezoPatch(config.layer(), config.x1, config.x2, config.width)
    return config.gain * piezo.patch_moment_per_volt(beam, patch, config.faces, config.model)


class IMSCConfig(ControllerConfig):
    """IMSC of the first ``modes`` modes of ``link`` (the 3-PRR paper): ``inputs`` its PZT patch sensors,
    ``outputs`` its PZT actuators (all on ``link``). ``beta``: the LQR weight of eq. 7; ``law``
    "rate" feeds back the compensated modal rate only (f_i = -k_d^i eta_c,i, the paper's
    experiment), "lqr" adds -k_p^i eta_i; without ``beta``, the weight with ``gain_margin_db`` on
    the sampled design model of the first ``design_modes`` modes, residual modes and spillover
    included (``margin_beta``). ``kd`` (one per mode): the rate gains k_d^i of eq. 5-6 given
    directly [1/s, per unit modal mass: eq. 6's eta'' + (2 xi omega + k_d) eta' + omega^2 eta,
    an added damping ratio k_d / (2 omega) below omega_c], law "rate" only, no LQR weight: how
    seed 000's printed gains 3.0 and 0.6 (section 6) are run. ``compensator_hz`` (one per mode) and
    ``compensator_damping``: omega_c and zeta_c of eq. 14 (omega_c above the mode, eq. 18, and
    below the Nyquist frequency). ``output_limit``: command saturation [V] (the D/A range)."""

    kind: Literal["imsc"] = "imsc"
    link: str
    modes: Annotated[int, Field(ge=1, le=10)] = 2
    beta: Annotated[float, Field(gt=0)] | None = None
    gain_margin_db: Annotated[float, Field(ge=0)] = 6.0
    design_modes: Annotated[int, Field(ge=1, le=20)] = 6
    law: Literal["rate", "lqr"] = "rate"
    kd: list[Annotated[float, Field(ge=0)]] | None = None
    compensator_hz: list[Annotated[float, Field(gt=0)]]
    compensator_damping: Annotated[float, Field(gt=0)] = 0.7
    output_limit: Annotated[float, Field(gt=0)] | None = None

    @model_validator(mode="after")
    def _per_mode(self):
        if len(self.compensator_hz) != self.modes:
            raise ValueError(f"compensator_hz: give one frequency per mode ({self.modes}), "
                             f"got {len(self.compensator_hz)}")
        if self.kd is not None:
            if len(self.kd) != self.modes:
                raise ValueError(f"kd: give one rate gain per mode ({self.modes}), got {len(self.kd)}")
            if self.beta is not None or self.law != "rate":
                raise ValueError("kd: given rate gains take law \"rate\" and no LQR weight beta")
        return self


class IMSC(Controller):
    """Modal filter -> per-mode compensated rate (and position) feedback -> modal synthesizer
    (the 3-PRR paper's eq. 5-14), designed on the plant from the link's analytic modes (the paper's
    assumed modes) and its bound PZT patches."""

    Config = IMSCConfig

    def design(self, plant):
        c = self.config
        rig = plant.rig
        if c.link not in rig.links:
            raise ValueError(f"link: no link {c.link!r} (links: {', '.join(rig.links)})")
        beam = rig.links[c.link].beam
        sensors = [self._instrument(plant.sensors, "inputs", name, "pzt_patch", c.link) for name in self.inputs]
        actuators = [self._instrument(plant.actuators, "outputs", name, "pzt_actuator", c.link) for name in c.outputs]
        gains = np.array([patch_sensor_gain(s, beam) for s in sensors])
        if np.ptp(gains) > 1e-9 * np.abs(gains).max():
            raise ValueError("inputs: the modal filter of eq. 10 takes identical sensors (one K_s)")
        n, N = c.modes, max(c.modes, c.design_modes)
        modes = analytic_modes(rig, c.link, N)
        model_modes, bending = rig.bending_modes(c.link)
        if len(bending) < N:
            raise ValueError(f"design_modes: link {c.link!r} has {len(bending)} in-plane modes, not {N}")
        centres = [(s.x1 + s.x2) / 2.0 for s in sensors]
        spans = [(a.x1, a.x2) for a in actuators]
        per_command = [actuator_moment_per_command(a, beam) for a in actuators]
        # assumed mode shapes (the paper's), with the built model's damping of each mode
        plant = ModalPlant(modes.omega, model_modes.damping_ratio[bending[:N]], curvature_matrix(modes, centres),
                           modal_input_matrix(modes, spans, per_command), float(gains[0]), n)
        self.filter = modal_filter_matrix(plant.psi[:, :n], plant.K_s)
        self.synthesizer = modal_synthesizer(plant.B[:n])
        parts = [srf_compensator(2 * math.pi * hz, c.compensator_damping, c.rate) for hz in c.compensator_hz]
        if c.kd is not None:  # the gains as given: no LQR weight
            self.beta, self.kp, self.kd = None, np.zeros(n), np.array(c.kd, dtype=float)
        else:
            self.beta = c.beta if c.beta is not None else margin_beta(plant, c.rate, parts, c.law, c.gain_margin_db)
            gains = [lqr_gains(w, z, self.beta) for w, z in zip(plant.omega[:n], plant.zeta[:n])]
            self.kp = np.array([g[0] for g in gains]) if c.law == "lqr" else np.zeros(n)
            self.kd = np.array([g[1] for g in gains])
        # the compensators, one per mode, stacked: x_i+ = A_i x_i + B_i eta_i, eta_c,i = C_i x_i + D_i eta_i
        self.comp_A = np.array([p[0] for p in parts])
        self.comp_B = np.array([p[1][:, 0] for p in parts])
        self.comp_C = np.array([p[2][0] for p in parts])
        self.comp_D = np.array([p[3][0, 0] for p in parts])
        self.reset()

    @staticmethod
    def _instrument(instruments: dict, key: str, name: str, kind: str, link: str):
        """The config of the bound instrument ``name``, a ``kind`` on ``link``."""
        config = getattr(instruments.get(name), "config", None)
        if config is None or config.kind != kind or config.link != link:
            raise ValueError(f"{key}: {name!r} is not a {kind} on link {link!r}")
        return config

    def signal_names(self) -> list[str]:
        """The modal filter's estimates eta_1 ... eta_n (eq. 9), published as ``<name>.eta<i>``."""
        return [f"eta{i + 1}" for i in range(self.config.modes)]

    def reset(self) -> None:
        self.state = np.zeros((self.config.modes, 2))

    def step(self, t, inputs):
        eta = self.filter @ np.asarray(inputs, dtype=float)
        rate = np.einsum("ij,ij->i", self.comp_C, self.state) + self.comp_D * eta
        self.state = np.einsum("ijk,ik->ij", self.comp_A, self.state) + self.comp_B * eta[:, None]
        u = self.synthesizer @ (-self.kp * eta - self.kd * rate)
        limit = self.config.output_limit
        return np.concatenate([u if limit is None else np.clip(u, -limit, limit), eta])

"""Independent modal space control (IMSC) of a smart link: design-time helpers (seed 000).

A link carries m strain sensors (PZT patches read as V_k = K_s w''(x_k)) and p PZT actuators
(moment pairs over [x1_k, x2_k]). In mass-normalised modal coordinates eta the link obeys
eta_i'' + 2 xi_i omega_i eta_i' + omega_i^2 eta_i = f_i (seed 000 eq. 1 with m_ii = 1), and
IMSC closes one loop per mode (eq. 5-6):

* modal filter (eq. 9-11): eta = Phi_m V_s, Phi_m = (Psi^T Psi)^-1 Psi^T / K_s with
  Psi_ki = phi_i''(x_k) -- eq. 11 prints phi, but the sensors read curvature (eq. 2), so Psi
  holds the mode shapes' curvatures;
* per-mode law f_i = -k_p^i eta_i - k_d^i eta_c,i, with the LQR gains of eq. 7-8 and eta_c,i
  the mode's rate through the second-order compensator of eq. 14;
* modal synthesizer: the actuator commands u with B u = f, B_ik = K_a,k (phi_i'(x2_k) -
  phi_i'(x1_k)) the modal force per command volt of actuator k (eq. 3), u = B^+ f (least norm).
"""

from __future__ import annotations

import math

import control
import numpy as np
from scipy.signal import cont2discrete


def curvature_matrix(modes, x) -> np.ndarray:
    """Psi (m, n): the modes' curvatures phi_i''(x_k) at the sensor points x_k (seed 000 eq. 11
    with phi'' for phi, as eq. 2 needs)."""
    return modes.ddphi(np.asarray(x, dtype=float)).T


def modal_filter_matrix(psi: np.ndarray, K_s: float) -> np.ndarray:
    """Phi_m (n, m) = (Psi^T Psi)^-1 Psi^T / K_s (seed 000 eq. 10): the least-squares modal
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
    B_ik = moment_per_command_k (phi_i'(x2_k) - phi_i'(x1_k)) (seed 000 eq. 3, before its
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
    """(k_p, k_d) of f = -k_p eta - k_d eta' minimising seed 000 eq. 7,
    J = int (omega^2 eta^2 + eta'^2) + beta f^2 dt, for eta'' + 2 zeta omega eta' + omega^2 eta = f:
    ``control.lqr`` on the mode's state (eta, eta'); eq. 8 is its closed form."""
    if not beta > 0:
        raise ValueError(f"LQR weight beta must be > 0, got {beta}")
    A = np.array([[0.0, 1.0], [-omega**2, -2.0 * zeta * omega]])
    K, _, _ = control.lqr(A, np.array([[0.0], [1.0]]), np.diag([omega**2, 1.0]), np.array([[beta]]))
    return float(K[0, 0]), float(K[0, 1])


def srf_compensator(omega_c: float, zeta_c: float, rate: float, c2: float = 1.0):
    """Discrete state space (A, B, C, D) at ``rate`` [Hz] of the compensator of seed 000 eq. 14,
    eta_c'' + 2 zeta_c omega_c eta_c' + omega_c^2 eta_c = c2 omega_c^2 eta_s', from the modal
    coordinate eta_s to eta_c: C(s) = c2 omega_c^2 s / (s^2 + 2 zeta_c omega_c s + omega_c^2),
    a rate estimate (c2 eta_s' well below omega_c, eq. 18) that rolls off above it. State
    (z, z') with z'' + 2 zeta_c omega_c z' + omega_c^2 z = c2 omega_c^2 eta_s, so eta_c = z'.
    Tustin's rule, not prewarped: it keeps the response at the controlled modes, well below
    omega_c, and maps omega_c itself to (2 / T) atan(omega_c T / 2)."""
    T = 1.0 / rate
    if not 0 < omega_c < math.pi * rate:
        raise ValueError(f"compensator frequency {omega_c / (2 * math.pi):.4g} Hz must lie below the "
                         f"Nyquist frequency {rate / 2:.4g} Hz")
    A = np.array([[0.0, 1.0], [-(omega_c**2), -2.0 * zeta_c * omega_c]])
    B = np.array([[0.0], [c2 * omega_c**2]])
    C = np.array([[0.0, 1.0]])
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, C, np.zeros((1, 1))), T, method="bilinear")
    return Ad, Bd, Cd, Dd

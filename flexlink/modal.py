"""Modes of the MuJoCo model itself, from a linearisation at the reference configuration.

The dynamics are differentiated numerically around ``qpos0`` at rest: qacc(q, v) from
``mj_forward`` (passive springs, tendon dampers and soft equality constraints included), so
that K = -M dqacc/dq and C = -M dqacc/dv. Modes solve K phi = omega^2 M phi with phi
mass-normalised; realised modal damping ratios are zeta_i = phi_i^T C phi_i / (2 omega_i).
A free-vibration decay (``free_decay``) cross-checks both in the time domain.

Loop-closure constraints (a link pinned to a platform) enter as their Jacobian G on the dofs:
the modes are then those of the constrained system G dq = 0, independent of how soft MuJoCo
makes the constraint.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from flexlink import lti


@dataclass
class Linearisation:
    dofs: np.ndarray
    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    G: np.ndarray | None = None  # loop-closure constraint Jacobian on the dofs (G dq = 0)


def linearise(model: mujoco.MjModel, dofs: np.ndarray, eps: float = 1e-7) -> Linearisation:
    """Mass, stiffness and damping matrices restricted to ``dofs`` (hinge and slide joints), the
    other dofs held: K = -d(M qacc)/dq on the dofs, i.e. -dF/dq of the generalised forces F,
    which stays right where held dofs couple through M (a link on a slider), by central
    differences of step ``eps`` (``lti.differentiate``). Coulomb friction (joint frictionloss)
    has no linearisation and is switched off there: the caller holds the joints it sticks
    (``Rig.system_dofs``)."""
    dofs = np.asarray(dofs)
    _qpos_addresses(model, dofs)
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    rows = full[dofs]
    D, _ = lti.differentiate(model, lambda d: d.qacc, eps, dofs)
    n = len(dofs)
    K = -rows @ D[:, :n]
    C = -rows @ D[:, n:]
    return Linearisation(dofs, full[np.ix_(dofs, dofs)], 0.5 * (K + K.T), 0.5 * (C + C.T))


def _qpos_addresses(model: mujoco.MjModel, dofs: np.ndarray) -> np.ndarray:
    jnt = model.dof_jntid[dofs]
    ok = np.isin(model.jnt_type[jnt], (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE))
    if not ok.all():
        raise ValueError("modal analysis supports hinge and slide joints only")
    return model.jnt_qposadr[jnt]


@dataclass
class ModelModes:
    """All modes of a linearisation, ascending: omega [rad/s], mass-normalised shapes (columns),
    modal damping ratios."""

    lin: Linearisation
    omega: np.ndarray
    shapes: np.ndarray
    damping_ratio: np.ndarray

    @property
    def hz(self) -> np.ndarray:
        return self.omega / (2 * np.pi)

    def elastic(self, inplane_mask: np.ndarray | None = None, share: float = 0.5) -> np.ndarray:
        """Indices of the elastic modes (omega above the rigid-body noise floor) whose kinetic
        energy lies mostly (> ``share``) in the dofs marked by ``inplane_mask``."""
        floor = 1e-6 * max(self.omega.max(), 1.0)
        idx = np.flatnonzero(self.omega > floor)
        if inplane_mask is None:
            return idx
        energy = self.shapes * (self.lin.M @ self.shapes)
        frac = energy[inplane_mask].sum(axis=0)
        return idx[frac[idx] > share]


def model_modes(lin: Linearisation) -> ModelModes:
    """With constraints G, the problem is solved on the null space N of G (q = N z) and the
    shapes mapped back, phi = N phi_z: M-orthonormal, G phi = 0. A soft constraint's stiffness
    and damping act only along G's rows, N^T K N = N^T K_free N, so they drop out."""
    import scipy.linalg

    N = np.eye(len(lin.dofs)) if lin.G is None else scipy.linalg.null_space(lin.G)
    w2, z = scipy.linalg.eigh(N.T @ lin.K @ N, N.T @ lin.M @ N)
    omega = np.sqrt(np.clip(w2, 0.0, None))
    shapes = N @ z
    shapes = shapes / np.sqrt(np.einsum("ij,ik,kj->j", shapes, lin.M, shapes))
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.einsum("ij,ik,kj->j", shapes, lin.C, shapes) / (2 * omega)
    zeta[~np.isfinite(zeta)] = 0.0
    return ModelModes(lin, omega, shapes, zeta)


def modal_dampers(modes: ModelModes, selected: np.ndarray, ratios) -> list[tuple[np.ndarray, float]]:
    """Fixed-tendon dampers that realise modal damping: a tendon with coefficients
    a_i = M phi_i and damping d_i = 2 zeta_i omega_i adds C = sum_i d_i a_i a_i^T, which is
    diagonal in the modes (phi_j^T C phi_k = 2 zeta_i omega_i delta_ij delta_ik by
    M-orthogonality) and leaves every other mode, rigid ones included, undamped."""
    out = []
    for i, zeta in zip(selected, ratios):
        coef = modes.lin.M @ modes.shapes[:, i]
        out.append((coef, 2.0 * zeta * modes.omega[i]))
    return out


@dataclass
class Decay:
    frequency_hz: float
    damping_ratio: float


def free_decay(model: mujoco.MjModel, dofs: np.ndarray, shape: np.ndarray, amplitude: float,
               duration: float, sample_dt: float | None = None) -> Decay:
    """Release the model from rest at qpos0 + amplitude * shape and fit the decay of the modal
    coordinate eta = p^T M (q - q0) / (p^T M p), sampled every ``sample_dt`` (default: every
    step): frequency from the mean period between peaks, damping ratio from the slope of the
    log peak amplitude (logarithmic decrement)."""
    from scipy.signal import find_peaks

    data = mujoco.MjData(model)
    qadr = _qpos_addresses(model, dofs)
    data.qpos[:] = model.qpos0
    data.qpos[qadr] += amplitude * shape
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    Mp = full[np.ix_(dofs, dofs)] @ shape
    project = Mp / (shape @ Mp)
    stride = max(1, int(round((sample_dt or 0.0) / model.opt.timestep)))
    samples = int(round(duration / (stride * model.opt.timestep)))
    eta = np.empty(samples)
    for k in range(samples):
        mujoco.mj_step(model, data, nstep=stride)
        eta[k] = project @ (data.qpos[qadr] - model.qpos0[qadr])
    t = (np.arange(samples) + 1) * stride * model.opt.timestep
    peaks, _ = find_peaks(eta)
    if len(peaks) < 4:
        raise ValueError("free decay: fewer than 4 peaks; run longer")
    tp = np.array([_parabolic_peak(t, eta, p) for p in peaks])
    period = np.mean(np.diff(tp[:, 0]))
    sigma = -np.polyfit(tp[:, 0], np.log(tp[:, 1]), 1)[0]
    omega_d = 2 * np.pi / period
    return Decay(1.0 / period, sigma / np.hypot(sigma, omega_d))


def _parabolic_peak(t: np.ndarray, y: np.ndarray, k: int) -> tuple[float, float]:
    """Peak time and value from a parabola through three samples around sample k."""
    if k == 0 or k == len(y) - 1:
        return t[k], y[k]
    a, b, c = y[k - 1], y[k], y[k + 1]
    denom = a - 2 * b + c
    off = 0.5 * (a - c) / denom if denom != 0 else 0.0
    return t[k] + off * (t[1] - t[0]), b - 0.25 * (a - c) * off

"""Design-time tool beside the loop: robust controllers for a piezo actuator on a flexible link
(the hub-angle paper, sections II.B and III).

The design model is the hub-angle paper's parametric LFT model (eq. 8-21): each of the first two
vibration modes is phi12 / (s^2 + 2 xi omega s + omega^2) (eq. 8) with the four uncertain
parameters phi12, 2 xi, omega and omega^2 (eq. 9-12), each p (1 + p delta) with |delta| <= 1,
pulled out of the mode as in eq. 13-20; a feedthrough term carries the modes above (the
paper's "high-frequency dynamics"), the 9th delta (eq. 21). Where the hub damping makes the
modes non-proportionally damped, a mode's residue is complex and its numerator is
phi12 (1 + r s): the mode is read as x + r x_dot (r = 0 is eq. 8 exactly).

All controllers K are for positive feedback u = K y (the lower LFT of ``control.hinfsyn``):

- ``hinf``: mixed sensitivity with the disturbance at the plant input: w = [d, n],
  z = [W_e y, W_u u], y_m = y + W_n n, so ||[W_e S G W_d, W_e T W_n; W_u K S G W_d, W_u K S W_n]||
  is minimised (``hinf_controller``: gamma bisection with SLICOT SB10FD, see there why not
  ``control.hinfsyn``); a disturbance at the input excites the modes as the hub does, so the
  design must damp them rather than cancel them.
- ``lsdp``: McFarlane-Glover H-inf loop shaping (section III.C, eq. 23): the shaped plant
  G_s = W_2 G W_1, the normalised-coprime-factor robust stabiliser K_s from two Riccati
  equations (``control.care``), K = W_1 K_s W_2, with stability margin epsilon.
- ``mu``: D-K iteration (section III.D, eq. 24-25): H-inf synthesis on D P D^-1 (the 9 real
  deltas treated as complex scalars, so the bound is conservative for them), then the
  complex-mu upper bound of the closed loop with slycot ``ab13md`` on a frequency grid, its
  D-scales fitted by stable minimum-phase first-order filters, repeated.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.optimize
from slycot import ab13md, sb10fd
from slycot.exceptions import SlycotError

from flexlink import lti
from flexlink import scenario as scenario_mod
from flexlink.errors import ScenarioError
from flexlink.loop import Experiment

PARAMETERS = ("phi12", "two_xi", "omega", "omega2")  # eq. 9-12, in this order per mode


# ---- the uncertain modal model (eq. 8-21) ---------------------------------------------------
@dataclass(frozen=True)
class Mode:
    """One mode, eq. 8: phi12 (1 + r s) / (s^2 + two_xi omega s + omega^2)."""

    phi12: float
    two_xi: float
    omega: float
    r: float = 0.0

    @property
    def hz(self) -> float:
        return self.omega / (2 * math.pi)


@dataclass(frozen=True)
class ModalModel:
    """Modes plus a feedthrough D (the static part of the modes left out)."""

    modes: tuple[Mode, ...]
    feedthrough: float

    def plant(self) -> control.StateSpace:
        """The nominal model, states (x_i, x_i_dot) per mode."""
        n = 4 * len(self.modes) + 1
        return lft_plant(self, Ranges.zero(len(self.modes)))[n, n]

    def perturbed(self, ranges: Ranges, delta) -> ModalModel:
        """The model at the uncertainty ``delta`` (9 values in [-1, 1], ``Ranges.labels`` order),
        the parameters varied directly (eq. 9-12): omega enters the damping term 2 xi omega and
        omega^2 the stiffness term, as in the LFT (eq. 14-16)."""
        delta = np.asarray(delta, dtype=float)
        modes = []
        for m, p, d in zip(self.modes, ranges.modes, delta[:-1].reshape(-1, 4)):
            damping = m.two_xi * (1 + p[1] * d[1]) * m.omega * (1 + p[2] * d[2])
            wn = m.omega * math.sqrt(1 + p[3] * d[3])
            modes.append(Mode(m.phi12 * (1 + p[0] * d[0]), damping / wn, wn, m.r))
        return ModalModel(tuple(modes), self.feedthrough * (1 + ranges.feedthrough * delta[-1]))


@dataclass(frozen=True)
class Ranges:
    """Relative ranges p (eq. 9-12) per mode (phi12, 2 xi, omega, omega^2) and of the
    feedthrough."""

    modes: tuple[tuple[float, float, float, float], ...]
    feedthrough: float
    rules: dict = field(default_factory=dict, compare=False)  # parameter label -> how chosen

    @classmethod
    def zero(cls, n_modes: int) -> Ranges:
        return cls(tuple((0.0,) * 4 for _ in range(n_modes)), 0.0)

    @property
    def labels(self) -> list[str]:
        return [f"mode{i + 1}_{p}" for i in range(len(self.modes)) for p in PARAMETERS] + ["feedthrough"]

    @property
    def values(self) -> list[float]:
        return [v for row in self.modes for v in row] + [self.feedthrough]


def lft_plant(model: ModalModel, ranges: Ranges) -> control.StateSpace:
    """The LFT of eq. 13-20: inputs [w_1..w_9, u], outputs [z_1..z_9, y], with the uncertainty
    closed as w = Delta z, Delta = diag(delta_1..delta_9) (eq. 21). Per mode, with states x, v:
    z_phi = phi u, f = phi u + p_phi w_phi (eq. 13); z_omega = omega v,
    V_omega = z_omega + p_omega w_omega (eq. 15); z_2xi = 2 xi V_omega,
    V_2xi = z_2xi + p_2xi w_2xi (eq. 14); z_omega2 = omega^2 x, V_omega2 = z_omega2 +
    p_omega2 w_omega2 (eq. 16); v_dot = f - V_2xi - V_omega2; y_i = x + r v. The feedthrough
    z_D = D u, y_D = D u + p_D w_D."""
    n = len(model.modes)
    nw = 4 * n + 1
    nx = 2 * n
    A = np.zeros((nx, nx))
    B = np.zeros((nx, nw + 1))
    C = np.zeros((nw + 1, nx))
    D = np.zeros((nw + 1, nw + 1))
    u = nw  # column of the control input; row nw is y
    for i, (m, p) in enumerate(zip(model.modes, ranges.modes)):
        x, v = 2 * i, 2 * i + 1
        wphi, wxi, wom, wom2 = 4 * i, 4 * i + 1, 4 * i + 2, 4 * i + 3
        A[x, v] = 1.0
        # v_dot = phi u + p_phi w_phi - 2xi (omega v + p_omega w_omega) - p_2xi w_2xi
        #         - omega^2 x - p_omega2 w_omega2
        A[v, v] = -m.two_xi * m.omega
        A[v, x] = -m.omega**2
        B[v, u] = m.phi12
        B[v, wphi] = p[0]
        B[v, wom] = -m.two_xi * p[2]
        B[v, wxi] = -p[1]
        B[v, wom2] = -p[3]
        D[wphi, u] = m.phi12
        C[wom, v] = m.omega
        C[wxi, v] = m.two_xi * m.omega
        D[wxi, wom] = m.two_xi * p[2]
        C[wom2, x] = m.omega**2
        C[nw, x] = 1.0
        C[nw, v] = m.r
    D[nw - 1, u] = model.feedthrough
    D[nw, u] += model.feedthrough
    D[nw, nw - 1] = ranges.feedthrough
    labels = ranges.labels
    return control.ss(A, B, C, D, inputs=[f"w:{k}" for k in labels] + ["u"],
                      outputs=[f"z:{k}" for k in labels] + ["y"])


def vertices(model: ModalModel, ranges: Ranges):
    """The 2^9 corner models of the uncertainty box."""
    n = len(ranges.values)
    for delta in itertools.product((-1.0, 1.0), repeat=n):
        yield model.perturbed(ranges, delta)


def modal_model(plant: control.StateSpace, n_modes: int = 2) -> ModalModel:
    """The ``n_modes`` lowest vibration modes of a stable SISO ``plant`` (complex pole pairs
    ascending; real poles are left to the feedthrough) in the form of eq. 8: a pair lambda,
    conj(lambda) with residue R contributes (2 Re R s - 2 Re(R conj(lambda))) / (s^2 + 2 xi omega
    s + omega^2), so phi12 = -2 Re(R conj(lambda)) and r = 2 Re R / phi12. The feedthrough is the
    static gain the modes kept do not give, G(0) - sum phi12 / omega^2 (a residual-mode
    correction)."""
    lam, V = np.linalg.eig(plant.A)
    W = np.linalg.inv(V)
    residue = (plant.C @ V)[0] * (W @ plant.B)[:, 0]
    pairs = [k for k in np.argsort(np.abs(lam)) if lam[k].imag > 1e-9 * max(1.0, abs(lam[k]))]
    if len(pairs) < n_modes:
        raise ValueError(f"the plant has {len(pairs)} vibration modes, fewer than {n_modes}")
    modes = []
    for k in pairs[:n_modes]:
        _, zeta = lti.modes(lam[k])
        phi12 = float(-2 * (residue[k] * np.conj(lam[k])).real)
        modes.append(Mode(phi12, float(2 * zeta), float(abs(lam[k])), float(2 * residue[k].real / phi12)))
    dc = float(np.real(plant(0.0)).squeeze())
    return ModalModel(tuple(modes), dc - sum(m.phi12 / m.omega**2 for m in modes))


def uncertain_model(models: list[ModalModel], margin: float = 1.1, floor: float = 0.05,
                    damping_floor: float = 0.5) -> tuple[ModalModel, Ranges]:
    """The nominal model and the box of eq. 9-12 that spans ``models`` (the hub-angle paper: its nominal
    0.1 kg and perturbed 0.4 kg tip loads). Each parameter's nominal value is the middle of its
    range over the models and p = max(floor, margin x half the range / the middle); 2 xi gets at
    least ``damping_floor`` (damping is the least known parameter), and every p stays below 0.95
    so that no parameter changes sign. r is not uncertain: its mean."""
    def centre(values, lo):
        lo_v, hi_v = min(values), max(values)
        mid = 0.5 * (lo_v + hi_v)
        return mid, min(max(lo, margin * 0.5 * (hi_v - lo_v) / abs(mid)), 0.95)

    modes, rows = [], []
    for i in range(len(models[0].modes)):
        ms = [m.modes[i] for m in models]
        phi, p_phi = centre([m.phi12 for m in ms], floor)
        xi, p_xi = centre([m.two_xi for m in ms], damping_floor)
        om, p_om = centre([m.omega for m in ms], floor)
        om2, p_om2 = centre([m.omega**2 for m in ms], floor)
        # omega^2's nominal is omega's squared (one nominal mode); its range still spans the models
        p_om2 = min(max(p_om2, max(abs(m.omega**2 / om**2 - 1) for m in ms) * margin), 0.95)
        modes.append(Mode(phi, xi, om, float(np.mean([m.r for m in ms]))))
        rows.append((p_phi, p_xi, p_om, p_om2))
    fd, p_fd = centre([m.feedthrough for m in models], floor)
    rule = (f"nominal: the middle of the range over the models; p = max({floor:g}, {margin:g} x half-range / "
            f"middle), 2 xi at least {damping_floor:g}, at most 0.95")
    ranges = Ranges(tuple(rows), p_fd)
    return ModalModel(tuple(modes), fd), Ranges(tuple(rows), p_fd, {k: rule for k in ranges.labels})


# ---- mixed-sensitivity H-inf ----------------------------------------------------------------
@dataclass(frozen=True)
class Weights:
    """Weights of the mixed-sensitivity problem (in the plant's units): W_d on the input
    disturbance, W_n on the sensor noise, W_e on the output, and on the command
    W_u(s) = effort (1 + s / w_c) / (1 + s / (100 w_c)), w_c = 2 pi ``rolloff_hz``: a command
    penalty that rises 100-fold above the modes designed for, so the controller rolls off
    before the modes the model leaves out (spillover)."""

    disturbance: float = 1.0
    noise: float = 0.1
    error: float = 1.0
    effort: float = 0.1
    rolloff_hz: float | None = None

    def effort_weight(self) -> control.StateSpace:
        if self.rolloff_hz is None:
            return _static([[self.effort]])
        wc = 2 * math.pi * self.rolloff_hz
        return control.ss(control.tf([self.effort / wc, self.effort], [1.0 / (100 * wc), 1.0]))


def performance_plant(plant: control.StateSpace, weights: Weights, n_uncertain: int = 0) -> control.StateSpace:
    """Generalised plant P: inputs [w_delta (n_uncertain), d, n, u], outputs
    [z_delta (n_uncertain), W_e y, W_u u, y + W_n n]; ``plant`` has inputs [w_delta, u] and
    outputs [z_delta, y] (the LFT of ``lft_plant``, or a nominal SISO plant for n_uncertain = 0)."""
    A, B, C, D = (np.asarray(M, dtype=float) for M in (plant.A, plant.B, plant.C, plant.D))
    k = n_uncertain
    nx = A.shape[0]
    Bw, Bu = B[:, :k], B[:, k:]
    Cz, Cy = C[:k], C[k:]
    Dzw, Dzu, Dyw, Dyu = D[:k, :k], D[:k, k:], D[k:, :k], D[k:, k:]
    w = weights
    # disturbance d enters with u: u_tot = u + W_d d
    B2 = np.hstack([Bw, w.disturbance * Bu, np.zeros((nx, 1)), Bu])
    C2 = np.vstack([Cz, w.error * Cy, np.zeros((1, nx)), Cy])
    D2 = np.zeros((k + 3, k + 3))
    D2[:k, :k] = Dzw
    D2[:k, k] = w.disturbance * Dzu[:, 0]
    D2[:k, k + 2] = Dzu[:, 0]
    D2[k, :k] = w.error * Dyw[0]
    D2[k, k] = w.error * w.disturbance * Dyu[0, 0]
    D2[k, k + 2] = w.error * Dyu[0, 0]
    D2[k + 1, k + 2] = 1.0
    D2[k + 2, :k] = Dyw[0]
    D2[k + 2, k] = w.disturbance * Dyu[0, 0]
    D2[k + 2, k + 1] = w.noise
    D2[k + 2, k + 2] = Dyu[0, 0]
    P = control.ss(A, B2, C2, D2)
    # the command output through W_u
    return control.ss(control.append(_static(np.eye(k + 1)), w.effort_weight(), _static([[1.0]])) * P)


def hinf_controller(P: control.StateSpace, nmeas: int = 1, ncon: int = 1,
                    rtol: float = 0.01) -> tuple[control.StateSpace, float]:
    """An H-inf controller of the generalised plant P within ``rtol`` of the optimal gamma, and
    its closed-loop norm ||lft(P, K)||_inf. Bisection on gamma with slycot ``sb10fd`` (the
    Glover-Doyle central controller at a given gamma), each candidate checked: the closed
    loop stable and its norm (``control.norm``) <= gamma. ``control.hinfsyn`` (SB10AD) is not
    used: near the optimal gamma its Riccati solutions are singular (its reported rcond drops to
    1e-15) and the controller it returns can miss its own gamma several-fold (a 2-mode beam
    with an extra zero output: gamma 0.016 reported, 1.88 achieved)."""
    def attempt(gamma):
        try:
            Ak, Bk, Ck, Dk, _ = sb10fd(P.nstates, P.ninputs, P.noutputs, ncon, nmeas, gamma, P.A, P.B, P.C, P.D)
        except (ValueError, ArithmeticError, SlycotError):
            return None
        K = control.ss(Ak, Bk, Ck, Dk)
        CL = P.lft(K, nu=ncon, ny=nmeas)
        if not np.all(CL.poles().real < 0):
            return None
        achieved = float(control.norm(CL, p="inf"))
        return (K, achieved) if achieved <= gamma * (1 + 1e-6) else None

    hi, best = 1.0, None
    for _ in range(60):
        best = attempt(hi)
        if best is not None:
            break
        hi *= 4.0
    else:
        raise ValueError("no stabilising H-inf controller found (gamma up to 4^60)")
    lo = 0.0
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi) if lo > 0 else hi / 4.0
        found = attempt(mid)
        if found is None:
            lo = mid
        else:
            hi, best = mid, found
        if lo == 0 and found is not None and hi < 1e-12:
            break
    return best


def hinf(plant: control.StateSpace, weights: Weights) -> tuple[control.StateSpace, float]:
    """Mixed-sensitivity H-inf controller (u = K y) of a SISO plant and its gamma (the
    closed-loop norm achieved)."""
    return hinf_controller(performance_plant(plant, weights))


# ---- H-inf loop shaping (McFarlane-Glover) --------------------------------------------------
def ncf_margin(Gs: control.StateSpace) -> tuple[float, np.ndarray, np.ndarray]:
    """epsilon_max = (1 + rho(X Z))^-1/2 of the normalised coprime factors of G_s = (A, B, C, D)
    and the Riccati solutions X, Z (Skogestad & Postlethwaite eq. 9.66-9.67 with D):
    with R = I + D D', S = I + D' D, A_r = A - B S^-1 D' C,
    A_r' X + X A_r - X B S^-1 B' X + C' R^-1 C = 0 and A_r Z + Z A_r' - Z C' R^-1 C Z +
    B S^-1 B' = 0."""
    A, B, C, D = (np.asarray(M, dtype=float) for M in (Gs.A, Gs.B, Gs.C, Gs.D))
    R = np.eye(D.shape[0]) + D @ D.T
    S = np.eye(D.shape[1]) + D.T @ D
    Si = np.linalg.inv(S)
    Ri = np.linalg.inv(R)
    Ar = A - B @ Si @ D.T @ C
    X, _, _ = control.care(Ar, B, _sym(C.T @ Ri @ C), S)
    Z, _, _ = control.care(Ar.T, C.T, _sym(B @ Si @ B.T), R)
    rho = max(np.linalg.eigvals(X @ Z).real)
    return 1.0 / math.sqrt(1.0 + rho), X, Z


def _sym(M: np.ndarray) -> np.ndarray:
    return 0.5 * (M + M.T)


def ncf_controller(Gs: control.StateSpace, gamma_factor: float = 1.1) -> tuple[control.StateSpace, float, float]:
    """The McFarlane-Glover robust stabiliser K_s (u = K_s y) of G_s at gamma = gamma_factor x
    gamma_min, gamma_min = 1 / epsilon_max (S&P eq. 9.68-9.69 with D):
    F = -S^-1 (D' C + B' X), L = (1 - gamma^2) I + X Z,
    A_K = A + B F + gamma^2 L'^-1 Z C' (C + D F), B_K = gamma^2 L'^-1 Z C', C_K = B' X,
    D_K = -D'. Returns (K_s, epsilon_max, epsilon = 1 / gamma)."""
    eps_max, X, Z = ncf_margin(Gs)
    A, B, C, D = (np.asarray(M, dtype=float) for M in (Gs.A, Gs.B, Gs.C, Gs.D))
    S = np.eye(D.shape[1]) + D.T @ D
    gamma = gamma_factor / eps_max
    F = -np.linalg.solve(S, D.T @ C + B.T @ X)
    L = (1 - gamma**2) * np.eye(A.shape[0]) + X @ Z
    LiZC = np.linalg.solve(L.T, Z @ C.T)
    Ak = A + B @ F + gamma**2 * LiZC @ (C + D @ F)
    Bk = gamma**2 * LiZC
    Ck = B.T @ X
    Dk = -D.T
    return control.ss(Ak, Bk, Ck, Dk), eps_max, 1.0 / gamma


def lsdp(plant: control.StateSpace, w1: control.StateSpace | float, w2: control.StateSpace | float = 1.0,
         gamma_factor: float = 1.1) -> tuple[control.StateSpace, float, float]:
    """H-inf loop-shaping controller K = W_1 K_s W_2 (eq. 23) with (epsilon_max, epsilon)."""
    W1, W2 = (_static([[w]]) if np.isscalar(w) else control.ss(w) for w in (w1, w2))
    Gs = control.minreal(W2 * plant * W1, verbose=False)
    Ks, eps_max, eps = ncf_controller(control.ss(Gs), gamma_factor)
    return control.ss(W1 * Ks * W2), eps_max, eps


# ---- mu by D-K iteration -------------------------------------------------------------------
@dataclass
class DKStep:
    gamma: float       # H-inf norm of the scaled closed loop achieved in the K step
    mu_peak: float     # peak over frequency of the complex-mu upper bound (ab13md) of the closed loop
    mu_frequency: float  # rad/s of the peak
    admissible: bool = True  # the controller stabilises the full models the design came from


def mu_bound(M: np.ndarray, n_scalar: int) -> tuple[float, np.ndarray]:
    """Upper bound of the structured singular value of M (complex) for ``n_scalar`` complex
    scalar blocks followed by one full complex block (the performance channel), with the
    D-scales normalised to 1 on the last block (slycot ``ab13md``)."""
    n = M.shape[0]
    nblock = np.array([1] * n_scalar + [n - n_scalar], dtype=np.int64)
    itype = np.full(len(nblock), 2, dtype=np.int64)
    bound, d, _, _ = ab13md(np.asarray(M, dtype=complex), nblock, itype)
    d = np.real(np.asarray(d)).ravel()
    d = d[: n_scalar] / d[-1]
    return float(bound), d


def _frequency_response(sys: control.StateSpace, omegas: np.ndarray) -> np.ndarray:
    A, B, C, D = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))
    eye = np.eye(A.shape[0])
    return np.array([C @ np.linalg.solve(1j * w * eye - A, B) + D for w in omegas])


def fit_scale(omegas: np.ndarray, magnitude: np.ndarray, weight: np.ndarray | None = None) -> control.StateSpace:
    """A stable, minimum-phase first-order filter k (s + z) / (s + p) whose magnitude fits
    ``magnitude`` over ``omegas`` in the weighted least-squares log sense (step 4 of the D-K
    algorithm; the weight is the mu bound, so the fit is closest where mu peaks)."""
    logm = np.log(magnitude)
    weight = np.ones_like(omegas) if weight is None else weight

    def resid(theta):
        k, z, p = np.exp(theta)
        return weight * (np.log(k * np.abs(1j * omegas + z) / np.abs(1j * omegas + p)) - logm)

    w0 = float(np.sqrt(omegas[0] * omegas[-1]))
    start = np.array([logm.mean(), math.log(w0), math.log(w0)])
    lo = np.array([-30.0, math.log(omegas[0] / 100), math.log(omegas[0] / 100)])
    hi = np.array([30.0, math.log(omegas[-1] * 100), math.log(omegas[-1] * 100)])
    sol = scipy.optimize.least_squares(resid, np.clip(start, lo + 1e-9, hi - 1e-9), bounds=(lo, hi))
    k, z, p = np.exp(sol.x)
    return control.ss(control.tf([k, k * z], [1.0, p]))


def dk_iteration(uncertain: control.StateSpace, n_uncertain: int, weights: Weights,
                 omegas: np.ndarray, iterations: int = 4,
                 admissible: Callable[[control.StateSpace], bool] = lambda K: True,
                 ) -> tuple[control.StateSpace, list[DKStep]]:
    """mu-synthesis by D-K iteration on the LFT plant ``uncertain`` (inputs [w_delta, u],
    outputs [z_delta, y]): start with D = I; K step: ``hinf_controller`` of D P D^-1; D step: the
    mu upper bound of the closed loop lft(P, K) on ``omegas`` with its D-scales, each fitted by
    ``fit_scale``. Stops after ``iterations`` or when the peak bound stops decreasing; returns
    the controller with the smallest peak bound among the ``admissible`` ones (the bound covers
    the uncertain model only: a controller of high order may still destabilise the full-order
    plant's unmodelled modes) and the history."""
    P = performance_plant(uncertain, weights, n_uncertain)
    k = n_uncertain
    nperf = 2
    scales = [_static([[1.0]])] * k
    history: list[DKStep] = []
    best = None
    for _ in range(iterations):
        Dl = control.append(*scales, _static(np.eye(nperf + 1)))
        Dr = control.append(*[_inverse(s) for s in scales], _static(np.eye(nperf + 1)))
        Ps = control.ss(Dl * P * Dr)
        K, gamma = hinf_controller(Ps)
        CL = P.lft(K)
        H = _frequency_response(CL, omegas)
        bounds, ds = zip(*(mu_bound(h, k) for h in H))
        bounds = np.array(bounds)
        peak = int(np.argmax(bounds))
        history.append(DKStep(float(gamma), float(bounds[peak]), float(omegas[peak]), admissible(K)))
        if history[-1].admissible and (best is None or bounds[peak] < best[0]):
            best = (bounds[peak], K)
        if len(history) > 1 and history[-1].mu_peak >= history[-2].mu_peak * (1 - 1e-3):
            break
        ds = np.array(ds)
        scales = [fit_scale(omegas, ds[:, i], bounds / bounds.max()) for i in range(k)]
    if best is None:
        raise ValueError(f"no D-K iterate stabilises the full models (mu bounds {[round(h.mu_peak, 3) for h in history]})")
    return best[1], history


def _static(gain) -> control.StateSpace:
    return control.ss([], [], [], np.atleast_2d(np.asarray(gain, dtype=float)))


def _inverse(s: control.StateSpace) -> control.StateSpace:
    A, B, C, D = s.A, s.B, s.C, s.D
    Di = np.linalg.inv(D)
    return control.ss(A - B @ Di @ C, B @ Di, -Di @ C, Di)


# ---- checks ------------------------------------------------------------------------------
def closed_loop_stable(plant: control.StateSpace, K: control.StateSpace) -> bool:
    """Whether u = K y stabilises ``plant`` (all closed-loop poles in the open left half plane,
    or inside the unit circle for discrete systems)."""
    cl = control.feedback(plant, K, sign=+1)
    poles = cl.poles()
    if control.isdtime(cl, strict=True):
        return bool(np.all(np.abs(poles) < 1.0))
    return bool(np.all(poles.real < 0.0))



# ---- from a rig ----------------------------------------------------------------------------
def link_plant(experiment, actuator: str, sensor: str, scale: float = 1.0) -> control.StateSpace:
    """The linear SISO plant from an actuator command to a sensor channel (times ``scale``)
    about qpos0 at rest (``flexlink.lti.linearize``: the motor's current loop and the sensor's
    electrical chain included), with every ``pid`` controller of the experiment (or ``Plant``)
    closed around it as the PD u = -(K_p y + K_d y_rate) it is for small motions (its K_i, slow
    against the modes, left out; its rate port must be connected)."""
    if actuator not in experiment.actuators:
        raise ValueError(f"actuator: no actuator {actuator!r} (actuators: {', '.join(experiment.actuators)})")
    loops = [c for c in experiment.controllers.values() if c.config.kind == "pid"]
    for c in loops:
        if len(c.inputs) != 2:
            raise ValueError(f"controllers.{c.name}: closing a pid in the design model needs its rate input")
    drives = [c.config.outputs[0] for c in loops]
    channels = [ch for c in loops for ch in c.inputs]
    try:
        P = lti.linearize(experiment, [*drives, actuator], [*channels, sensor])
    except lti.LinearizationError as exc:
        raise ValueError(str(exc).replace("inputs:", "actuator:").replace("outputs:", "sensor:")) from None
    n_in, n_out = len(drives) + 1, len(channels) + 1
    F = np.zeros((n_in, n_out))
    for k, c in enumerate(loops):
        F[k, 2 * k] = -c.config.kp
        F[k, 2 * k + 1] = -c.config.kd
    closed = control.feedback(P, _static(F), sign=+1)
    return control.ss(closed.A, closed.B[:, -1:], scale * closed.C[-1:], scale * closed.D[-1:, -1:],
                      inputs=[actuator], outputs=[sensor])


@dataclass
class Design:
    """A synthesised controller (continuous, u = K y in the plant's units) with its figures
    (gamma, epsilon, mu) and, for ``mu``, the D-K iterations."""

    method: str
    K: control.StateSpace
    figures: dict
    history: list[DKStep] = field(default_factory=list)


METHODS = ("hinf", "lsdp", "mu")
HINF_WEIGHTS = Weights(error=3.0, effort=0.1, rolloff_hz=20.0)
MU_WEIGHTS = Weights(error=1.0, effort=0.1, rolloff_hz=10.0)
LSDP_W1 = 30.0
MU_GRID = np.logspace(-1, 3, 60)  # rad/s
# the hub-angle paper's perturbed model: the 0.4 kg tip load (the nominal is 0.1 kg)
PERTURBATION = ("links.beam.tip.mass=0.4",)
SCALE = 1e3  # design units per sensor unit: the hub-angle paper's tip deflection in mm


def design(method: str, nominal: ModalModel, ranges: Ranges,
           admissible: Callable[[control.StateSpace], bool] = lambda K: True) -> Design:
    """One of the hub-angle paper's three designs on the uncertain model. Weights (the paper gives none,
    assumed): plant output in mm, command in amplifier volts; ``hinf`` W_d = 1 V, W_n = 0.1 mm,
    W_e = 3 / mm, W_u = 0.1 / V rising 100-fold from 20 Hz (above mode 2); ``lsdp`` W_1 = 30 V/mm
    (loop gain about 10 at mode 1), W_2 = 1, gamma = 1.1 gamma_min; ``mu`` W_e = 1 / mm, the
    rest as ``hinf``, D-K on the 9 deltas of ``ranges``, keeping the best ``admissible`` iterate."""
    G = nominal.plant()
    if method == "hinf":
        K, gamma = hinf(G, HINF_WEIGHTS)
        return Design(method, K, {"gamma": gamma})
    if method == "lsdp":
        K, eps_max, eps = lsdp(G, LSDP_W1)
        return Design(method, K, {"epsilon_max": eps_max, "epsilon": eps, "gamma": 1.0 / eps})
    if method == "mu":
        K, history = dk_iteration(lft_plant(nominal, ranges), len(ranges.values), MU_WEIGHTS, MU_GRID,
                                  admissible=admissible)
        return Design(method, K, {"mu": min(h.mu_peak for h in history if h.admissible)}, history)
    raise ValueError(f"method: {method!r} is not one of {', '.join(METHODS)}")


@dataclass(frozen=True)
class Checks:
    """The continuous controller on every vertex of the uncertainty box, and the continuous and
    the discrete one on the full linear models the box spans (nominal first)."""

    vertices: int
    unstable_vertices: int
    stable_full_models: list[bool]
    stable_full_models_discrete: list[bool]


@dataclass
class Synthesis:
    """A robust design from the rig (``synthesize``): the design, the models it came from and its
    checks; ``controller`` is the discrete one (Tustin at ``rate``) for the sensor's own units."""

    design: Design
    actuator: str
    sensor: str
    rate: float
    nominal: ModalModel
    ranges: Ranges
    models: list[ModalModel]
    checks: Checks
    controller: control.StateSpace


def synthesize(nominal_plant, method: str, rate: float, actuator: str = "pzt", sensor: str = "tip",
               scale: float = SCALE, perturb: Sequence[str] = PERTURBATION) -> Synthesis:
    """The hub-angle paper's design on a rig (an ``Experiment`` or a controller's ``Plant``): the 2-mode
    uncertain model (sensor output times ``scale``) spanning the rig and its variant with the
    ``perturb`` overrides (``key.path=value``; its ``pid`` loops closed as on the rig, no other
    controller), the ``method``'s design and its checks."""
    if method not in METHODS:
        raise ValueError(f"method: {method!r} is not one of {', '.join(METHODS)}")
    if not rate > 0:
        raise ValueError(f"rate: {rate:g} must be > 0")
    scenario = nominal_plant.rig.scenario
    loops = {name: c.config.model_dump(exclude_unset=True) for name, c in nominal_plant.controllers.items()
             if c.config.kind == "pid"}
    try:
        perturbed = Experiment(scenario_mod.revised(scenario, perturb, controllers=loops))
    except ScenarioError as exc:
        raise ScenarioError("\n".join(f"{line} (in the perturbed model: perturb = {' '.join(perturb)})"
                                       for line in str(exc).splitlines())) from None
    plants = [link_plant(e, actuator, sensor, scale) for e in (nominal_plant, perturbed)]
    models = [modal_model(p) for p in plants]
    nominal, ranges = uncertain_model(models)
    d = design(method, nominal, ranges, admissible=lambda K: all(closed_loop_stable(p, K) for p in plants))
    K = d.K
    Kd = control.sample_system(K, 1.0 / rate, method="tustin")
    checks = Checks(2 ** len(ranges.values), sum(not closed_loop_stable(v.plant(), K) for v in vertices(nominal, ranges)),
                    [closed_loop_stable(p, K) for p in plants],
                    [closed_loop_stable(control.sample_system(p, 1.0 / rate, "zoh"), Kd) for p in plants])
    controller = control.ss(Kd.A, Kd.B * scale, Kd.C, Kd.D * scale, Kd.dt)
    return Synthesis(d, actuator, sensor, rate, nominal, ranges, models, checks, controller)


def _built_in(method: str):
    def robust(plant, rate: float, inputs: list[str], outputs: list[str], perturb: Sequence[str] = PERTURBATION,
               scale: float = SCALE) -> control.StateSpace:
        if len(inputs) != 1 or len(outputs) != 1:
            raise ValueError(f"{method}: one input channel and one output actuator, not {len(inputs)} and {len(outputs)}")
        return synthesize(plant, method, rate, outputs[0], inputs[0], scale, perturb).controller

    robust.__name__ = robust.__qualname__ = f"{method}_design"
    robust.__doc__ = (f"The ``statespace`` design ``{method}``: the hub-angle paper's {method} controller (``synthesize``) "
                      "from the controller's one input channel to its one actuator, at its rate.")
    return robust


hinf_design, lsdp_design, mu_design = (_built_in(m) for m in METHODS)

"""Design-time tool beside the loop: ARX identification from a run (the tube paper, section 3, eq. 1)
and the discrete PID of eq. 2 tuned on the identified model.

ARX (eq. 1): y(t) + a_1 y(t-1) + ... + a_na y(t-na) = b_1 u(t-nk) + ... + b_nb u(t-nk-nb+1)
+ e(t), fitted by linear least squares on the estimation data (``arx``). The data are the
input and output series of a run at one sample rate, each with its mean removed (the paper's
pre-processing). Because a chirp sweeps the band in time, the two halves of a record are
interleaved blocks (even blocks estimate, odd blocks validate), so both halves cover the whole
band; the fit on the held-out half is Ljung's ``compare`` figure 100 (1 - |y - y_sim| /
|y - mean y|) with y_sim the model simulated over each held-out block from the measured
initial conditions. Resonances and damping ratios are those of the poles of A(z),
s = ln(z) / T_s.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import control
import numpy as np
import scipy.signal

from flexlink import lti
from flexlink import scenario as scenario_mod
from flexlink.loop import Experiment

RESONANCE_DAMPING = 0.05  # a pole pair damped less than this is a resonance
BLOCK_S = 1.0  # the interleaved estimation and held-out blocks [s]


@dataclass(frozen=True)
class ARX:
    """A(z^-1) y = B(z^-1) u at sample period ``dt``: a = [1, a_1..a_na], b the coefficients of
    z^-nk .. z^-(nk+nb-1)."""

    a: np.ndarray
    b: np.ndarray
    nk: int
    dt: float

    @property
    def numerator(self) -> np.ndarray:
        """B as a polynomial in z^-1 from z^0 (nk leading zeros)."""
        return np.concatenate([np.zeros(self.nk), self.b])

    def simulate(self, u: np.ndarray, y_past: np.ndarray | None = None, u_past: np.ndarray | None = None) -> np.ndarray:
        """Output of the model for input u, from the initial conditions of the past outputs and
        inputs (most recent first; zero if not given)."""
        num = self.numerator
        with warnings.catch_warnings():  # a high-order B with tiny leading terms is not an error
            warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
            zi = scipy.signal.lfiltic(num, self.a, y_past if y_past is not None else [],
                                      u_past if u_past is not None else [])
            return scipy.signal.lfilter(num, self.a, u, zi=zi)[0]

    def poles(self) -> tuple[np.ndarray, np.ndarray]:
        """Natural frequencies [Hz] and damping ratios of the complex pole pairs of A(z),
        ascending."""
        z = np.roots(self.a)
        hz, zeta = lti.modes(z[z.imag > 1e-12], self.dt)
        order = np.argsort(hz)
        return hz[order], zeta[order]

    def resonances(self, band_hz: float | None = None, max_damping: float = RESONANCE_DAMPING
                   ) -> tuple[list[float], list[float]]:
        """The resonances: pole pairs damped below ``max_damping`` (a high-order fit also has
        well-damped poles that only shape the response between the modes), up to ``band_hz``."""
        hz, zeta = self.poles()
        keep = (zeta < max_damping) & (hz <= (band_hz if band_hz is not None else np.inf))
        return hz[keep].tolist(), zeta[keep].tolist()

    def system(self) -> control.TransferFunction:
        """B(z) / A(z) as a discrete transfer function (in powers of z)."""
        n = max(len(self.a), len(self.numerator))
        den = np.concatenate([self.a, np.zeros(n - len(self.a))])
        num = np.concatenate([self.numerator, np.zeros(n - len(self.numerator))])
        return control.tf(num, den, self.dt)


def _regressors(u: np.ndarray, y: np.ndarray, na: int, nb: int, nk: int, start: int, stop: int):
    """Rows t in [start, stop) of Phi = [-y(t-1) .. -y(t-na), u(t-nk) .. u(t-nk-nb+1)] and y(t)."""
    t = np.arange(start, stop)
    cols = [-y[t - i] for i in range(1, na + 1)] + [u[t - nk - j] for j in range(nb)]
    return np.column_stack(cols), y[t]


def lag(na: int, nb: int, nk: int) -> int:
    return max(na, nk + nb - 1)


def arx(u: np.ndarray, y: np.ndarray, na: int, nb: int, nk: int = 1, dt: float = 1.0,
        segments: list[tuple[int, int]] | None = None) -> ARX:
    """Least-squares ARX fit (eq. 1) of y on u over the sample ranges ``segments`` (each
    [start, stop); default the whole record), the regressors of each range from its own
    samples."""
    if na < 0 or nb < 1 or nk < 0:
        raise ValueError(f"need na >= 0, nb >= 1, nk >= 0 (got {na}, {nb}, {nk})")
    p = lag(na, nb, nk)
    segments = segments or [(0, len(y))]
    rows = [_regressors(u, y, na, nb, nk, max(s, 0) + p, e) for s, e in segments if e - s > p]
    if not rows:
        raise ValueError("too few samples for the model orders")
    Phi = np.vstack([r[0] for r in rows])
    target = np.concatenate([r[1] for r in rows])
    theta, *_ = np.linalg.lstsq(Phi, target, rcond=None)
    return ARX(np.concatenate([[1.0], theta[:na]]), theta[na:], nk, dt)


def fit_pct(model: ARX, u: np.ndarray, y: np.ndarray, segments: list[tuple[int, int]]) -> float:
    """Ljung's fit 100 (1 - |y - y_sim| / |y - mean y|) over ``segments``, the model simulated
    over each from the measured past outputs and inputs."""
    p = lag(len(model.a) - 1, len(model.b), model.nk)
    err, ys = [], []
    for s, e in segments:
        s0 = s + p
        if e - s0 < 1:
            continue
        y_past = y[s0 - 1 :: -1][: len(model.a) - 1] if s0 > 0 else None
        u_past = u[s0 - 1 :: -1][: len(model.numerator) - 1] if s0 > 0 else None
        sim = model.simulate(u[s0:e], y_past, u_past)
        err.append(y[s0:e] - sim)
        ys.append(y[s0:e])
    y_all = np.concatenate(ys)
    return float(100.0 * (1.0 - np.linalg.norm(np.concatenate(err)) / np.linalg.norm(y_all - y_all.mean())))


def interleaved_halves(n: int, block: int) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """Blocks of ``block`` samples, the even ones for estimation, the odd ones held out."""
    edges = list(range(0, n, block)) + [n]
    blocks = list(zip(edges[:-1], edges[1:]))
    return blocks[0::2], blocks[1::2]


@dataclass
class Identification:
    """An ARX fit: the model, its fit on the held-out half [%], and its resonances."""

    model: ARX
    fit_pct: float
    resonances_hz: list[float]
    damping: list[float]


def identify(u: np.ndarray, y: np.ndarray, dt: float, na: int, nb: int, nk: int = 1,
             block_s: float = BLOCK_S, band_hz: float | None = None) -> Identification:
    """Means removed, ARX on the even ``block_s`` blocks, fit on the odd ones, resonances up to
    ``band_hz`` (default: Nyquist); too few samples for the orders is a ValueError (``check_data``)."""
    check_data(len(y), dt, na, nb, nk, block_s)
    u = np.asarray(u, dtype=float) - np.mean(u)
    y = np.asarray(y, dtype=float) - np.mean(y)
    est, val = interleaved_halves(len(y), max(1, int(round(block_s / dt))))
    model = arx(u, y, na, nb, nk, dt, est)
    hz, zeta = model.resonances(band_hz if band_hz is not None else 0.5 / dt)
    return Identification(model, fit_pct(model, u, y, val), hz, zeta)


def _series(keys, actuator: str, channel: str) -> dict[str, str]:
    """The series keys of ``actuator``'s command and ``channel`` among a run's ``keys``; a
    ValueError naming the one it lacks."""
    wanted = {f"actuators/{actuator}": "actuator", f"sensors/{channel}": "channel"}
    for key, what in wanted.items():
        if key not in keys:
            names = sorted(k.split("/", 1)[1] for k in keys if k.startswith(key.split("/")[0]))
            raise ValueError(f"{what}: the run has no {key} (has: {', '.join(names)})")
    return wanted


def sample_period(exp, actuator: str, channel: str) -> float:
    """Before running: the sample period [s] of ``channel`` in a run of ``exp``, the actuator
    and the channel checked as ``from_result`` checks them."""
    from flexlink import metrics

    _series(metrics.series_keys(exp), actuator, channel)
    sensor = next(s for s in exp.sensors.values() if channel in s.channel_names())
    ty = next(c.period for c in exp.clocks if sensor in c.sensors) * exp.dt
    tu = next(c.period for c in exp.clocks if actuator in c.commands) * exp.dt
    if not math.isclose(tu, ty, rel_tol=1e-9):
        raise ValueError(_two_clocks(actuator, channel, 1 / tu, 1 / ty))
    return ty


def _two_clocks(actuator: str, channel: str, fu: float, fy: float) -> str:
    return (f"channel: {channel} is sampled at {fy:g} Hz and {actuator} at {fu:g} Hz: set "
            f"simulation.record_rate = {fu:g} (or read the sensor from a controller at that rate)")


def check_data(n: int, dt: float, na: int, nb: int, nk: int, block_s: float = BLOCK_S) -> None:
    """Before fitting (and, from the duration, before running): ``n`` samples at ``dt`` must give
    ``identify``'s estimation half more equations than ARX(na, nb) has coefficients, and a
    held-out block longer than the model's lag; a ValueError naming ``duration`` or ``na``."""
    block = max(1, int(round(block_s / dt)))
    est, val = interleaved_halves(n, block)
    p = lag(na, nb, nk)
    rows = sum(max(0, e - s - p) for s, e in est)
    if not any(e - s > p for s, e in val):
        raise ValueError(f"duration: {n} samples at {1 / dt:g} S/s: the fit needs a {block_s:g} s block to estimate on "
                         f"and a held-out block longer than the model's lag ({p} samples): give at least "
                         f"{(block + p + 1) * dt:.6g} s")
    if rows <= na + nb:
        raise ValueError(f"na: ARX({na}, {nb}) has {na + nb} coefficients and the estimation half {rows} equations: "
                         "lower --na / --nb or run longer")


def plausibility(found: Identification) -> tuple[str | None, list[str]]:
    """(the reason a fit cannot be right, or None; warnings): a held-out fit below 0 % predicts
    worse than the output's mean; poles outside the unit circle (negative damping) make an
    unstable model, which a passive rig is not."""
    model = found.model
    z = np.roots(model.a)
    unstable = z[np.abs(z) > 1.0]
    hz, zeta = model.poles()
    growing = [f"{f:.4g} Hz ({d:.3g})" for f, d in zip(hz, zeta) if d < 0]
    na, nb = len(model.a) - 1, len(model.b)
    why = (f"{len(unstable)} of the {na} poles of A(z) lie outside the unit circle (negative damping at "
           f"{', '.join(growing[:5])}{', ...' if len(growing) > 5 else ''})" if len(unstable) else "")
    if found.fit_pct < 0:
        return (f"ARX({na}, {nb}) fits the held-out half {found.fit_pct:.3g} %, worse than the output's mean"
                + (f": {why}" if why else "")), []
    return None, [f"ARX({na}, {nb}): {why}: an unstable model of a passive rig"] if why else []


def from_result(result, actuator: str, channel: str) -> tuple[np.ndarray, np.ndarray, float]:
    """(u, y, dt) of a run: u the command of ``actuator``, y the sensor ``channel``, both on the
    same clock."""
    ku, ky = _series(result.keys(), actuator, channel)
    tu, ty = result.t(ku), result.t(ky)
    if len(tu) != len(ty) or not np.allclose(tu, ty):
        raise ValueError(_two_clocks(actuator, channel, 1 / (tu[1] - tu[0]), 1 / (ty[1] - ty[0])))
    return result[ku], result[ky], float(tu[1] - tu[0])


# ---- design on the identified model ------------------------------------------------------
def state_space(model: ARX) -> control.StateSpace:
    """Realisation whose state is the past of the data,
    x(t) = [y(t-1) .. y(t-na), u(t-1) .. u(t-nk-nb+1)]: x(t+1) = A x(t) + B u(t),
    y(t) = C x(t) + D u(t), with y(t) = -sum a_i y(t-i) + sum b_j u(t-nk-j+1) (D = b_1 when
    nk = 0)."""
    na, nb, nk = len(model.a) - 1, len(model.b), model.nk
    nu = nk + nb - 1  # past inputs kept
    n = na + nu
    num = model.numerator  # coefficients of u(t - k), k = 0..nk+nb-1
    C = np.zeros(n)
    C[:na] = -model.a[1:]
    C[na:] = num[1 : nu + 1]
    D = num[0]
    A = np.zeros((n, n))
    B = np.zeros(n)
    A[0] = C  # y(t) becomes y(t-1) of the next step
    B[0] = D
    for i in range(1, na):
        A[i, i - 1] = 1.0
    if nu:
        B[na] = 1.0  # u(t) becomes u(t-1)
        for j in range(1, nu):
            A[na + j, na + j - 1] = 1.0
    return control.ss(A, B[:, None], C[None, :], [[D]], model.dt)


def pid_controller(kp: float, ki: float, kd: float, dt: float) -> control.TransferFunction:
    """The discrete PID of eq. 2 as the ``pid`` kind runs it on a measurement y with reference 0:
    u = -(K_p + K_i T_s / (1 - z^-1) + K_d (1 - z^-1) / T_s) y (K_i = K_p / T_i, K_d = K_p T_d)."""
    z = control.tf([1.0, 0.0], [1.0], dt)
    return -(kp + ki * dt * z / (z - 1) + kd * (z - 1) / (z * dt)) if ki else -(kp + kd * (z - 1) / (z * dt))


def closed_loop_modes(model: ARX, K, band_hz: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Natural frequencies [Hz] and damping of the closed-loop poles of u = K y around the ARX
    model in the band (None if the loop is unstable)."""
    poles = control.feedback(state_space(model), control.ss(K), sign=+1).poles()
    if np.any(np.abs(poles) >= 1.0):
        return None
    z = poles[np.abs(poles) > 1e-9].astype(complex)
    hz, zeta = lti.modes(z, model.dt)
    keep = (np.angle(z) > 0) & (hz <= band_hz)  # Im ln(z) > 0
    return hz[keep], zeta[keep]


@dataclass(frozen=True)
class PDTuning:
    """Gains of eq. 2 tuned on a model, the least damping of the target modes, and the
    closed-loop modes in the band."""

    kp: float
    ki: float
    kd: float
    min_damping: float
    modes_hz: list[float]
    damping: list[float]


def signed_grid(lo: float, hi: float, n: int) -> np.ndarray:
    """-10^hi .. -10^lo, 0, 10^lo .. 10^hi, n logarithmic steps each way: gains of both signs (a
    sensor on the face opposite its actuator reads with a negative gain)."""
    return np.concatenate([-np.logspace(lo, hi, n)[::-1], [0.0], np.logspace(lo, hi, n)])


def tune_pid(model: ARX, targets_hz, kp_grid: np.ndarray | None = None, kd_grid: np.ndarray | None = None) -> PDTuning:
    """PD gains of eq. 2 (K_i = 0: the task is damping, not tracking) tuned on the ARX model, the
    way the paper tuned its PID in simulation on the identified model for its dominant modes
    (sections 4 and 6): on the grid (default K_p of +-1e-4 .. 1, K_d of +-1e-8 .. 1e-3 and 0,
    ``signed_grid``), the gains whose closed loop around the model is stable and whose
    least-damped target mode (the closed-loop pole nearest each of ``targets_hz``) is best
    damped."""
    kp_grid = signed_grid(-4, 0, 9) if kp_grid is None else kp_grid
    kd_grid = signed_grid(-8, -3, 11) if kd_grid is None else kd_grid
    best = None
    band = 1.5 * max(targets_hz)
    for kp in kp_grid:
        for kd in kd_grid:
            modes = closed_loop_modes(model, pid_controller(kp, 0.0, kd, model.dt), band)
            if modes is None or not len(modes[1]):
                continue
            nearest = [int(np.argmin(np.abs(modes[0] - f))) for f in targets_hz]
            worst = float(np.min(modes[1][nearest]))
            if best is None or worst > best.min_damping:
                best = PDTuning(float(kp), 0.0, float(kd), worst, modes[0].tolist(), modes[1].tolist())
    if best is None:
        raise ValueError("no gains on the grid stabilise the identified model")
    return best


def plot(found: Identification, u: np.ndarray, y: np.ndarray, path, output: str = "y", unit: str = "") -> None:
    """Amplitude spectra (|DFT|, in the unit of the output) of the measured output and of the
    ARX model's simulated output: the model as a broad translucent band, the measurement drawn
    over it, so that neither hides the other."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    u = u - u.mean()
    y = y - y.mean()
    sim = found.model.simulate(u)
    f = np.fft.rfftfreq(len(y), found.model.dt)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(f, np.abs(np.fft.rfft(sim)), lw=3.0, alpha=0.45, color="C1",
                label=f"ARX, fit {found.fit_pct:.1f} % (held out)", zorder=1)
    ax.semilogy(f, np.abs(np.fft.rfft(y)), lw=0.6, color="k", label="measured", zorder=2)
    for r in found.resonances_hz:
        ax.axvline(r, color="k", lw=0.4, ls=":")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"|DFT of {output}| [{unit}]" if unit else f"|DFT of {output}|")
    top = min(f[-1], 1.5 * max(found.resonances_hz, default=f[-1]))
    shown = np.abs(np.fft.rfft(y))[f <= top]
    ax.set_xlim(0, top)
    ax.set_ylim(shown.max() * 1e-5, shown.max() * 3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=120)
    plt.close(fig)


# ---- model-based design on the identified model (LQG) -----------------------------------
def modes_of(poles: np.ndarray, dt: float, band_hz: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies [Hz] and damping ratios of the complex discrete poles up to
    ``band_hz``, s = ln(z) / T_s, ascending."""
    z = np.asarray(poles, dtype=complex)
    hz, zeta = lti.modes(z[(z.imag > 1e-12) & (np.abs(z) > 1e-12)], dt)
    keep = hz <= band_hz
    order = np.argsort(hz[keep])
    return hz[keep][order], zeta[keep][order]


def split_modes(sys: control.StateSpace, band_hz: float, max_damping: float = RESONANCE_DAMPING
                ) -> tuple[control.StateSpace, control.StateSpace]:
    """sys = modes + rest: the resonant pole pairs up to ``band_hz`` (damping below
    ``max_damping``) and the remaining dynamics, by an ordered real Schur form (orthogonal, so
    the ARX shift realisation's conditioning does not enter) and the Sylvester equation that
    decouples the two blocks (the spectral split of Hsu and Hou's reduction). D goes with the
    rest."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    dt = sys.dt

    def resonant(re, im):
        z = complex(re, im)
        if abs(im) < 1e-12 or abs(z) < 1e-12:
            return False
        hz, zeta = lti.modes(z, dt)
        return hz <= band_hz and zeta < max_damping

    T, Z, k = scipy.linalg.schur(A, output="real", sort=resonant)
    X = scipy.linalg.solve_sylvester(T[:k, :k], -T[k:, k:], -T[:k, k:])  # A11 X - X A22 = -A12
    Bz, Cz = Z.T @ B, C @ Z
    modes = control.ss(T[:k, :k], Bz[:k] - X @ Bz[k:], Cz[:, :k], np.zeros_like(D), dt)
    rest = control.ss(T[k:, k:], Bz[k:], Cz[:, :k] @ X + Cz[:, k:], D, dt)
    return modes, rest


def design_model(model: ARX, band_hz: float) -> control.StateSpace:
    """The model a controller is designed on: the identified resonances in the band, plus the
    rest of the ARX model as its static gain one sample late (the quasi-static response of the
    modes above the band, which sets the zeros between the modes of a collocated pair; the
    excitation, a chirp up to the band edge, does not support more of the model above it)."""
    modes, rest = split_modes(state_space(model), band_hz)
    residual = float(np.real(rest(1.0)))
    delayed = control.ss([[0.0]], [[1.0]], [[residual]], [[0.0]], model.dt)
    return modes + delayed


def lqg(plant: control.StateSpace, rho: float) -> control.StateSpace:
    """Discrete LQG controller u = K y (the feedback sign inside K) for a single-input
    single-output plant: regulator ``control.dlqr`` with Q = C'C, R = rho (output energy
    against command energy); steady-state Kalman filter ``control.dlqe`` with process noise at
    the input and the dual weight, W / V = 1 / rho (symmetric root locus: estimator and
    regulator equally fast). Current-estimator form, x_hat = x_pred + L (y - C x_pred), so the
    command uses the measurement of the same instant (the loop applies it at once)."""
    A, B, C = (np.asarray(m, dtype=float) for m in (plant.A, plant.B, plant.C))
    if np.any(np.asarray(plant.D)):
        raise ValueError("lqg: the plant must be strictly proper (nk >= 1)")
    K, *_ = control.dlqr(A, B, C.T @ C, [[rho]])
    W = B @ B.T / rho
    _, P, _ = control.dlqe(A, np.eye(len(A)), C, (W + W.T) / 2, [[1.0]])  # the covariance of B w, exactly symmetric
    M = P @ C.T / (C @ P @ C.T + 1.0)  # filter gain (dlqe's L = A M is the predictor's)
    n = A.shape[0]
    filt = np.eye(n) - M @ C
    return control.ss((A - B @ K) @ filt, (A - B @ K) @ M, -K @ filt, -K @ M, plant.dt)


@dataclass(frozen=True)
class LoopCheck:
    """A closed loop u = K y around a plant (``loop_check``)."""

    stable: bool
    max_pole_radius: float
    gain_margin_db: float
    phase_margin_deg: float
    modes_hz: list[float]
    damping: list[float]


def loop_check(plant: control.StateSpace, K: control.StateSpace, band_hz: float) -> LoopCheck:
    """Closed loop of u = K y around ``plant``: stable, gain margin [dB] (the gain change, up or
    down, to the nearest phase crossover of L = -P K: those of ``control.stability_margins``
    and z = 1 and z = -1, where a discrete L is real and which it does not report), phase
    margin [deg] (the least rotation, either way, that takes a gain crossover to -1), in-band
    closed-loop modes."""
    poles = control.feedback(plant, K, sign=+1).poles()
    loop = -plant * K
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gms, pms, *_ = control.stability_margins(loop, returnall=True)
    factors = [float(g) for g in np.atleast_1d(gms) if np.isfinite(g) and g > 0]
    factors += [1.0 / abs(v) for v in (complex(loop(1.0)).real, complex(loop(-1.0)).real) if v < 0]
    # the phase rotation, either way, that takes each gain crossover to -1
    pms = [abs((float(p) + 180.0) % 360.0 - 180.0) for p in np.atleast_1d(pms) if np.isfinite(p)]
    hz, zeta = modes_of(poles, plant.dt, band_hz)
    return LoopCheck(bool(np.all(np.abs(poles) < 1.0)), float(np.max(np.abs(poles))),
                     min((abs(20 * math.log10(k)) for k in factors), default=math.inf), min(pms, default=math.inf),
                     hz.tolist(), zeta.tolist())


GAIN_MARGIN_DB = 6.0  # textbook minimum margins of a design check
PHASE_MARGIN_DEG = 30.0


@dataclass(frozen=True)
class LQGDesign:
    """``design_lqg``'s controller (u = K y, discrete) with its weight, the least in-band
    closed-loop damping, its loop around the full ARX model and around the design model, the
    design model's open-loop modes, and the predicted attenuation [%] at each of them."""

    rho: float
    min_damping: float
    controller: control.StateSpace
    arx: LoopCheck
    design_model: LoopCheck
    open_loop_hz: list[float]
    open_loop_damping: list[float]
    attenuation_pct: list[float]


def design_lqg(model: ARX, band_hz: float, rhos: np.ndarray | None = None) -> LQGDesign:
    """LQG on the identified model: the design model (``design_model``), the weight rho from
    ``rhos`` (default 10^8 .. 10^1 in 1/4 decades) chosen as the one whose loop around the
    full ARX model is stable with gain margin >= 6 dB and phase margin >= 30 deg and damps the
    least-damped in-band closed-loop pole best. Returns the controller, its checks and the
    predicted attenuation 100 (1 - |S|) [%] of the fed-back output at each identified
    resonance (``sensitivity`` on the full ARX model)."""
    plant = design_model(model, band_hz)
    full = state_space(model)
    rhos = np.logspace(8, 1, 29) if rhos is None else np.asarray(rhos, dtype=float)
    best = None
    for rho in rhos:
        K = lqg(plant, float(rho))
        check = loop_check(full, K, band_hz)
        if not (check.stable and check.gain_margin_db >= GAIN_MARGIN_DB
                and check.phase_margin_deg >= PHASE_MARGIN_DEG) or not check.damping:
            continue
        worst = min(check.damping)
        if best is None or worst > best[1]:
            best = (float(rho), worst, K, check)
    if best is None:
        raise ValueError("no weight on the grid gives a loop around the ARX model with the margins")
    rho, worst, K, check = best
    hz, zeta = modes_of(plant.poles(), model.dt, band_hz)
    attenuation = (100.0 * (1.0 - sensitivity(full, K, hz))).tolist()
    return LQGDesign(rho, worst, K, check, loop_check(plant, K, band_hz), hz.tolist(), zeta.tolist(), attenuation)


def arx_lqg_design(plant, rate: float, inputs: list[str], outputs: list[str], excitation: dict, duration: float,
                   na: int, nb: int, nk: int = 1, band_hz: float = 1000.0) -> control.StateSpace:
    """The ``statespace`` design ``arx_lqg`` (the tube paper's section 3 and 6): run the plant's rig
    with the ``excitation`` signal (a ``signals`` table, e.g. a chirp) on the controller's one
    actuator at its rate for ``duration`` [s], every sensor recorded at that rate and no other
    controller; fit ARX(``na``, ``nb``, ``nk``) from the command to the controller's one input
    channel (``identify``, resonances up to ``band_hz``) and design the LQG controller on it
    (``design_lqg``), as ``flexlink identify --design lqg`` does."""
    if len(inputs) != 1 or len(outputs) != 1:
        raise ValueError(f"arx_lqg: one input channel and one output actuator, not {len(inputs)} and {len(outputs)}")
    excite = {"excitation": {"kind": "open_loop", "rate": rate, "outputs": list(outputs), "signal": dict(excitation)}}
    scenario = scenario_mod.revised(plant.rig.scenario, [f"simulation.duration={float(duration)!r}",
                                                         f"simulation.record_rate={float(rate)!r}"], controllers=excite)
    u, y, dt = from_result(Experiment(scenario).run(), outputs[0], inputs[0])
    found = identify(u, y, dt, na, nb, nk, band_hz=band_hz)
    return design_lqg(found.model, band_hz).controller


def sensitivity(plant: control.StateSpace, K: control.StateSpace, hz) -> np.ndarray:
    """|S| = |1 / (1 - P K)| at ``hz``: the closed-loop over open-loop response of the fed-back
    output to any disturbance of the plant, wherever it enters."""
    z = np.exp(2j * math.pi * np.asarray(hz, dtype=float) * plant.dt)
    return np.array([abs(1.0 / (1.0 - complex(plant(x)) * complex(K(x)))) for x in np.atleast_1d(z)])

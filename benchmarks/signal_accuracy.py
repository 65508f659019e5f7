"""Accurate gauge signals per second (issue 19): flexlink's chain against Exudyn's ANCF cable on
the gauges' signals of a free release, each against the exact Euler-Bernoulli solution.

The beam of scenarios/seed004_clamped_chain.toml (Mohamed 2005: spring steel 0.5 m x 1 mm x
20 mm, clamped), released at rest from the static deflection under a transverse tip force P of
5 mm tip deflection (P = 3 EI delta / L^3), free vibration for ``--duration`` s; the surface
strain c w''(x, t) at the gauges (4.5 / 18 / 32 cm from the clamp) sampled at 1 kHz.

Reference: the modal superposition w''(x, t) = sum_i q_i(t) phi_i''(x) over ``--modes`` (2000)
clamped-free modes, mass-normalised, q_i(0) = <phi_i, w_0> = P phi_i(L) / omega_i^2 (the mode's
virtual work under the load: K w_0 = P delta_L, K phi_i = omega_i^2 M phi_i), q_i'(0) = 0,
q_i(t) the free response of q'' + 2 zeta_i omega_i q' + omega_i^2 q = 0. At t = 0 the sum is
the static moment P (L - x) / EI (tests/test_signal_reference.py). Three variants:

* ``undamped``: zeta_i = 0 (the scenario's damping_ratios emptied), the full band;
* ``damped``: the seed's ratios (0.005, 0.0036, 0.003) on modes 1-3 and above them the
  stiffness-proportional continuation zeta_3 omega_i / omega_3 that flexlink realises (README,
  "Damping and timestep"); Exudyn's cable is damped the same way (``vs_exudyn.exudyn_released``:
  bending damping beta EI and a modal damping matrix on its nodes for modes 1-3);
* ``band150``: undamped, model and reference recorded at every step through the same ideal
  zero-phase low-pass at 150 Hz (``band_limited``), then sampled at 1 kHz: what a 1 kHz rig
  with an anti-alias filter sees.

flexlink's chain runs in three forms at each element count: the default (one-mode clamp
closure), ``clamp_closure_modes = 3`` (``links.chain.clamp_closure3``) and that with
``simulation.phase_correction`` (``rig._correct_phase``), the opt-in levers of issue 19.

Error: the largest over the three gauges of the RMS error over the record relative to the
reference's RMS. Speed: real-time factor (simulated s per wall s) of the run that produces the
samples (flexlink: ``mj_step`` between samples and one precomputed curvature product per
sample; Exudyn: ``SolveDynamic`` with curvature sensors stored in memory), best of
``--repeat`` interleaved repetitions. For each target (5 / 2 / 1 %) and variant: the fastest
configuration of each code within it, and the ratio of their real-time factors.

    python benchmarks/signal_accuracy.py [--quick] [--repeat 2] [--json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import scipy.fft

sys.path.insert(0, str(Path(__file__).resolve().parent))
from vs_exudyn import BENCH, TIP_DEFLECTION, chain_rig, exudyn_released, release_from_tip_load  # noqa: E402

from flexlink import scenario  # noqa: E402

GAUGES = np.array([0.045, 0.18, 0.32])
RATE = 1000.0
BAND_HZ = 150.0
TARGETS = {"5%": 5.0, "2%": 2.0, "1%": 1.0}
VARIANTS = ("undamped", "damped", "band150")
# (clamp closure modes, phase correction): the default, then the opt-in levers of issue 19
FLEXLINK_OPTIONS = ((1, False), (3, False), (3, True))
CHAIN = (10, 14, 16, 20, 28, 40, 56, 80)
CHAIN_QUICK = (10, 14, 16, 20, 28)
EXUDYN = [(6, 5e-4), (8, 2.5e-4), (8, 1.25e-4), (12, 2.5e-4), (12, 1.25e-4), (16, 1.25e-4), (16, 6.25e-5), (24, 6.25e-5),
          (24, 3.125e-5), (32, 1.5625e-5)]
# Exudyn's modal damping matrix (ObjectGenericODE2) stalls its solver beyond 8 elements (16
# elements at 62.5 us: no 2 s run within 40 min on this machine), so damped runs stop there
EXUDYN_DAMPED_MAX = 8
EXUDYN_QUICK = [(8, 2.5e-4), (8, 1.25e-4), (12, 2.5e-4), (12, 1.25e-4), (16, 1.25e-4), (16, 6.25e-5)]


def beam():
    return scenario.load(BENCH).links["beam"].beam()


def damping_ratios() -> list[float]:
    return list(scenario.load(BENCH).links["beam"].damping_ratios)


# ---- reference --------------------------------------------------------------------------------
def clamped_free(n: int, L: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """beta_i L (cos b cosh b = -1, Newton on cos b + 1 / cosh b from (i - 1/2) pi), and the
    unit-mass-normalised (int phi^2 dx = L) shape's tip value phi_i(L) and curvature
    phi_i''(x_g) / beta_i^2 at the gauges, from the classical
    phi = cosh - cos - s (sinh - sin), s = (cosh b + cos b) / (sinh b + sin b), written without
    overflow: cosh bx - s sinh bx = e^{-bx} + r (e^{b(x - L)} - e^{-b(x + L)}) with
    r = (sin b - cos b - e^{-b}) / (1 - e^{-2b} + 2 e^{-b} sin b)."""
    b = (np.arange(1, n + 1) - 0.5) * np.pi
    b[0] = 1.875
    for _ in range(50):
        sech = 2 * np.exp(-b) / (1 + np.exp(-2 * b))
        b -= (np.cos(b) + sech) / (-np.sin(b) - np.tanh(b) * sech)
    e = np.exp(-b)
    den = 1 - e**2 + 2 * e * np.sin(b)
    s = (1 + e**2 + 2 * e * np.cos(b)) / den
    r = (np.sin(b) - np.cos(b) - e) / den

    def hyperbolic(xi):  # cosh(b xi) - s sinh(b xi)
        return np.exp(-b * xi) + r * (np.exp(b * (xi - 1)) - np.exp(-b * (xi + 1)))

    tip = hyperbolic(1.0) - np.cos(b) + s * np.sin(b)
    xi = GAUGES[:, None] / L
    curv = hyperbolic(xi) + np.cos(b * xi) - s * np.sin(b * xi)
    return b, tip, curv


def modal_damping(omega: np.ndarray, ratios) -> np.ndarray:
    """The seed's ratios on the first modes, zeta_k omega_i / omega_k above (flexlink's law)."""
    zeta = np.zeros_like(omega)
    if ratios:
        k = len(ratios)
        zeta[:k] = ratios
        zeta[k:] = ratios[-1] * omega[k:] / omega[k - 1]
    return zeta


def reference(times: np.ndarray, ratios=(), modes: int = 2000) -> np.ndarray:
    """Curvature w''(x_g, t) at the gauges, shape (len(times), 3): the modal superposition."""
    bm = beam()
    L, EI, mu = bm.length, bm.EI, bm.mu
    b, tip, curv = clamped_free(modes, L)
    beta = b / L
    omega = beta**2 * math.sqrt(EI / mu)
    force = 3 * EI * TIP_DEFLECTION / L**3
    # phi = shape / sqrt(mu L): q_i(0) phi_i''(x) = P phi(L) phi''(x) / omega^2
    amplitude = force * tip * beta**2 * curv / (mu * L * omega**2)  # (3, modes)
    zeta = modal_damping(omega, list(ratios))
    # q(t) / q(0) = Re[(s2 e^{s1 t} - s1 e^{s2 t}) / (s2 - s1)], s = -zeta w +- w sqrt(zeta^2 - 1)
    root = omega * np.sqrt(zeta.astype(complex) ** 2 - 1)
    s1, s2 = -zeta * omega + root, -zeta * omega - root
    out = np.empty((len(times), len(GAUGES)))
    for k in range(0, len(times), 20000):  # bounded memory
        t = times[k:k + 20000, None]
        out[k:k + 20000] = np.real((s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1)) @ amplitude.T
    return out


def band_limited(y: np.ndarray, rate: float, band: float = BAND_HZ) -> np.ndarray:
    """Ideal zero-phase low-pass along axis 0 of a record sampled at ``rate`` from 1 / rate on,
    then sampled at RATE: the DCT-II (the record's even extension, period 2T, so no jump where
    it wraps) with the cosines above ``band`` zeroed. Recorded at every step (rate = 1 / dt),
    well above the 1 kHz sampling, so the modes above RATE / 2 that alias into the band when
    sampled at RATE are filtered out as a rig's analogue anti-alias filter does."""
    c = scipy.fft.dct(y, type=2, axis=0, norm="ortho")
    hz = np.arange(len(y)) * rate / (2 * len(y))
    c[hz > band] = 0.0
    every = round(rate / RATE)
    return scipy.fft.idct(c, type=2, axis=0, norm="ortho")[every - 1::every]


def rms_error_pct(model: np.ndarray, ref: np.ndarray) -> list[float]:
    return [float(v) for v in 100 * np.sqrt(np.mean((model - ref) ** 2, axis=0) / np.mean(ref**2, axis=0))]


# ---- flexlink ---------------------------------------------------------------------------------
def flexlink_chain(n: int, damped: bool, duration: float, closure_modes: int = 1, phase: bool = False,
                   dt: float | None = None):
    """The clamped chain (the clamp closure on ``closure_modes`` modes, Euler's phase correction
    or not) at its automatic timestep (or ``dt``, a whole fraction of the sample period):
    (row, run) where run(every_step) -> (curvature at the gauges, at 1 kHz or every step, wall s)."""
    overrides = [f"links.beam.clamp_closure_modes={closure_modes}", f"simulation.phase_correction={str(phase).lower()}"]
    overrides += [] if damped else ["links.beam.damping_ratios=[]"]
    if dt is not None:
        overrides.append(f"simulation.dt={dt!r}")
    r = chain_rig(n, True, overrides)
    m = r.model
    per_sample = round(1.0 / (RATE * m.opt.timestep))
    if abs(per_sample * m.opt.timestep * RATE - 1) > 1e-9:
        raise ValueError(f"dt {m.opt.timestep} does not divide the sample period")
    samples = round(duration * RATE)
    read = r.links["beam"].curvature_operator(GAUGES)

    def run(every_step: bool = False):
        d = release_from_tip_load(r)
        steps = 1 if every_step else per_sample
        out = np.empty((samples * per_sample // steps, len(GAUGES)))
        start = time.perf_counter()
        for k in range(len(out)):
            mujoco.mj_step(m, d, nstep=steps)
            out[k] = read(d)
        return out, time.perf_counter() - start

    model = f"chain {n}" + (f" closure{closure_modes}" if closure_modes != 1 else "") + (" phase" if phase else "")
    return {"code": "flexlink", "default": closure_modes == 1 and not phase, "model": model, "elements": n, "dt": m.opt.timestep, "nv": m.nv}, run


# ---- Exudyn -----------------------------------------------------------------------------------
def exudyn_cable(n: int, dt: float, damped: bool, duration: float):
    """Exudyn's ANCF cable (``vs_exudyn.exudyn_released``, damped as flexlink's chain is) with
    curvature sensors at the gauges, stored in memory every 1 / RATE s or every step."""
    import exudyn as exu
    from exudyn.itemInterface import SensorBody

    h = beam().length / n
    sensors = []

    def add(mbs, elements):  # called per system built: keep the last one's
        sensors.clear()
        for x in GAUGES:
            k = min(int(x / h), n - 1)
            sensors.append(mbs.AddSensor(SensorBody(bodyNumber=elements[k], localPosition=[x - k * h, 0, 0],
                                                    outputVariableType=exu.OutputVariableType.CurvatureLocal,
                                                    storeInternal=True, writeToFile=False)))

    mbs, _, _, solve = exudyn_released(n, dt, duration, damping_ratios() if damped else (), add)
    def run(every_step: bool = False):
        period = dt if every_step else 1.0 / RATE
        solve.settings.solution.sensors.writePeriod = period
        wall = solve()
        data = [mbs.GetSensorStoredData(s) for s in sensors]
        t = np.arange(1, round(duration / period) + 1) * period
        keep = np.searchsorted(data[0][:, 0], t - 0.5 * period)
        return np.stack([d[keep, 1] for d in data], axis=1), wall

    return {"code": "Exudyn", "default": True, "model": f"ANCF cable {n}", "elements": n, "dt": dt}, run


# ---- the study --------------------------------------------------------------------------------
def study(chain, exudyn, duration: float, repeat: int, modes: int) -> dict:
    times = np.arange(1, round(duration * RATE) + 1) / RATE
    refs = {False: reference(times, (), modes), True: reference(times, damping_ratios(), modes)}
    configs = []
    for damped in (False, True):
        configs += [(damped, *flexlink_chain(n, damped, duration, *c)) for n in chain for c in FLEXLINK_OPTIONS]
        configs += [(damped, *exudyn_cable(n, dt, damped, duration)) for n, dt in exudyn
                    if not damped or n <= EXUDYN_DAMPED_MAX]
    walls = [[] for _ in configs]
    signals = [None] * len(configs)
    for _ in range(repeat):  # interleaved: a change of machine load hits every configuration
        for k, (_, _, run) in enumerate(configs):
            signals[k], wall = run()
            walls[k].append(wall)
    rows = []
    for (damped, row, run), sig, wall in zip(configs, signals, walls):
        speed = {"wall_s": min(wall), "rtf": duration / min(wall)}
        if damped:
            errors = {"damped": rms_error_pct(sig, refs[True])}
        else:
            errors = {"undamped": rms_error_pct(sig, refs[False]), "band150": band_error_pct(run(True)[0], row["dt"], modes)}
        rows += [row | {"variant": v, "gauge_error_pct": e, "error_pct": max(e)} | speed for v, e in errors.items()]
    return {"rows": rows, "best": best(rows), "ratios": ratios(best(rows)),
            "ratios_default": ratios(best(rows), "flexlink default")}


def band_error_pct(every_step: np.ndarray, dt: float, modes: int) -> list[float]:
    """The band150 error of a record taken at every step: model and reference (its modes below
    the step's Nyquist frequency) through the same ``band_limited``."""
    rate = 1.0 / dt
    times = np.arange(1, len(every_step) + 1) * dt
    bm = beam()
    b = clamped_free(modes, bm.length)[0]
    hz = (b / bm.length) ** 2 * math.sqrt(bm.EI / bm.mu) / (2 * np.pi)
    ref = reference(times, (), max(4, int(np.sum(hz < rate / 2))))
    return rms_error_pct(band_limited(every_step, rate), band_limited(ref, rate))


CODES = {"flexlink": lambda r: r["code"] == "flexlink", "flexlink default": lambda r: r["code"] == "flexlink" and r["default"],
         "Exudyn": lambda r: r["code"] == "Exudyn"}


def best(rows) -> dict:
    """{variant: {target: {code: fastest row within it, or None}}}; "flexlink" with the opt-in
    levers, "flexlink default" without."""
    out = {}
    for variant in VARIANTS:
        out[variant] = {}
        for name, pct in TARGETS.items():
            within = [r for r in rows if r["variant"] == variant and r["error_pct"] <= pct]
            out[variant][name] = {code: max(filter(pick, within), key=lambda r: r["rtf"], default=None)
                                  for code, pick in CODES.items()}
    return out


def ratios(best_rows, code: str = "flexlink") -> dict:
    """{"variant target": flexlink RTF / Exudyn RTF} where both reach the target."""
    out = {}
    for variant, targets in best_rows.items():
        for name, pair in targets.items():
            if pair[code] and pair["Exudyn"]:
                out[f"{variant} {name}"] = pair[code]["rtf"] / pair["Exudyn"]["rtf"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds of the release")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--modes", type=int, default=2000, help="modes of the reference")
    parser.add_argument("--quick", action="store_true", help="fewer configurations (chain <= 56, Exudyn <= 16 elements)")
    parser.add_argument("--json", action="store_true", help="print the table, then the results as one JSON line")
    args = parser.parse_args()
    try:
        import exudyn
    except ImportError:
        sys.exit("benchmarks/signal_accuracy.py: needs Exudyn: pip install -e '.[bench]'")
    res = study(CHAIN_QUICK if args.quick else CHAIN, EXUDYN_QUICK if args.quick else EXUDYN,
                args.duration, args.repeat, args.modes)
    res |= {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "mujoco": mujoco.__version__, "exudyn": exudyn.__version__, "duration": args.duration,
            "repeat": args.repeat, "modes": args.modes}
    _print(res)
    if args.json:
        print(json.dumps(res))


def _print(res: dict) -> None:
    print(f"{'variant':9s} {'model':24s} {'dt [s]':>10s} {'gauge RMS error 4.5/18/32 cm [%]':>34s} {'RTF':>8s}")
    for r in res["rows"]:
        e = " / ".join(f"{v:6.2f}" for v in r["gauge_error_pct"])
        print(f"{r['variant']:9s} {r['code'] + ' ' + r['model']:24s} {r['dt']:10.4g} {e:>34s} {r['rtf']:8.3f}")
    print("\nfastest within each target (largest gauge RMS error):")
    for variant, targets in res["best"].items():
        for name, pair in targets.items():
            cells = [f"{code} {r['model']} dt {r['dt']:.3g} RTF {r['rtf']:.3f}" if r else f"{code} none"
                     for code, r in pair.items()]
            key = f"{variant} {name}"
            both = [f"{label} {res[k][key]:.2f}" for label, k in (("ratio", "ratios"), ("default", "ratios_default")) if key in res[k]]
            print(f"  {variant:9s} <= {name:3s}: {'; '.join(cells + both)}")
    print(f"(run {res['date']}, MuJoCo {res['mujoco']}, Exudyn {res['exudyn']}, reference {res['modes']} modes)")


if __name__ == "__main__":
    main()

"""Layer 7: the figures of a run that papers report, from its ``Result``.

Names are dotted (``step.hub_pd.overshoot_pct``); a scenario's ``[paper]`` table uses the same
names, so the run prints simulated and reported values side by side:

* ``step.<controller>.rise_time`` [s] (10-90 %), ``.settling_time`` [s] (2 % band, from the
  step instant t0; None if the run ends outside the band), ``.overshoot_pct`` [%] — for each
  controller with a step reference, of its first input (the measured joint), relative to the
  commanded step;
* ``vibration.<channel>.rms``, ``.peak`` (largest |y|) over the whole run and ``.residual_rms``,
  ``.residual_peak`` after the last step has settled, and ``.peaks_hz`` (up to three dominant
  frequencies of the amplitude spectrum, ascending) — for every channel of a sensor on a link
  (strain gauges, piezo patches and films, accelerometers, tip position);
* ``effort.<actuator>.rms``, ``.peak`` of the commands of each actuator a controller drives.

A metric that has no value for a run is ``Undefined`` with the reason (JSON: ``null``, the
reason under ``"undefined"``; ``jsonable``): a settling time when the run ends outside the band,
an overshoot when the response never reached the target, a non-finite number.

Building blocks of the metric tables of reproductions and sweeps (``flexlink.evaluation``):
windowed statistics over [t0, t1] (``window_stat``), the reduction of a metric against a baseline and the attenuation
between two windows (``reduction_pct``), the maximum amplitude error of an estimate against a
reference series (``amplitude_error_pct``), Welch's PSD (``welch_psd``), the spectral peak
nearest each given frequency (``nearest_peaks``), and a frequency response between two series
(``frf_h1``) at a frequency or its resonance (``frf_at``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from flexlink.instruments.sensors import LinkSensorConfig
from flexlink.link_modes import analytic_modes
from flexlink.signals import StepCommand

RISE_BAND = (0.1, 0.9)
SETTLING_BAND = 0.02
N_PEAKS = 3
# spectral peaks below this share of the largest are ignored (the Hann window's highest side
# lobe is at -31.5 dB = 2.7 %)
PEAK_FLOOR = 0.05



@dataclass(frozen=True)
class Undefined:
    """A metric without a value for this run, and why."""

    reason: str

    def __bool__(self) -> bool:
        return False

    def __str__(self) -> str:
        return f"undefined ({self.reason})"


Value = float | list[float] | Undefined


# ---- step response --------------------------------------------------------------------------
def _first_crossing(t: np.ndarray, s: np.ndarray, level: float) -> float | None:
    """First time the (normalised) response s reaches ``level``, interpolated linearly."""
    above = np.flatnonzero(s >= level)
    if len(above) == 0:
        return None
    k = above[0]
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (level - s[k - 1]) / (s[k] - s[k - 1]) * (t[k] - t[k - 1]))


def step_response(t: np.ndarray, y: np.ndarray, target: float, t0: float = 0.0) -> dict[str, Value]:
    """Rise time (10-90 %), settling time (2 %) and overshoot [%] of y after a step to
    ``target`` at t0, relative to the move from y(t0) to the target; times from t0."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    before = np.flatnonzero(t < t0)
    y0 = y[before[-1]] if len(before) else y[0]
    after = t >= t0
    if not after.any() or target == y0:
        why = Undefined("no samples after the step" if not after.any() else "the step does not move the target")
        return {"rise_time": why, "settling_time": why, "overshoot_pct": why}
    t, s = t[after] - t0, (y[after] - y0) / (target - y0)
    lo, hi = (_first_crossing(t, s, level) for level in RISE_BAND)
    outside = np.flatnonzero(np.abs(s - 1.0) > SETTLING_BAND)
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(s) - 1:
        settling = Undefined(f"the run ends outside the {100 * SETTLING_BAND:g} % band")
    else:
        k = outside[-1]
        level = 1.0 + math.copysign(SETTLING_BAND, s[k] - 1.0)
        settling = float(t[k] + (level - s[k]) / (s[k + 1] - s[k]) * (t[k + 1] - t[k]))
    peak_s = float(s.max())
    if peak_s >= 1.0 or not isinstance(settling, Undefined):
        overshoot = 100.0 * max(0.0, peak_s - 1.0)
    else:  # still on its way: the overshoot is yet to come, or not
        overshoot = Undefined(f"the response has not reached the target (at most {100 * peak_s:.3g} % of the step)")
    return {
        "rise_time": Undefined(f"the response never reached {100 * RISE_BAND[1]:g} % of the step")
        if lo is None or hi is None else hi - lo,
        "settling_time": settling,
        "overshoot_pct": overshoot,
    }


# ---- vibration ------------------------------------------------------------------------------
def rms(y: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(y))))


def peak(y: np.ndarray) -> float:
    return float(np.max(np.abs(y)))


def amplitude_spectrum(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided amplitude spectrum (f [Hz], A) of the linearly detrended, Hann-windowed
    signal, scaled so that a sine of amplitude a on a frequency bin shows A = a."""
    import scipy.signal

    y = np.asarray(y, float)
    window = np.hanning(len(y))
    spectrum = np.fft.rfft(scipy.signal.detrend(y) * window)
    return np.fft.rfftfreq(len(y), t[1] - t[0]), 2.0 * np.abs(spectrum) / window.sum()


def spectral_peaks(f: np.ndarray, a: np.ndarray, n: int = N_PEAKS) -> list[float]:
    """Frequencies of the n largest local maxima of the spectrum above ``PEAK_FLOOR`` of the
    largest, ascending; each refined between bins by a parabola through the log amplitudes."""
    import scipy.signal

    if len(a) < 3 or a.max() <= 0.0:
        return []
    k, _ = scipy.signal.find_peaks(a, height=PEAK_FLOOR * a.max())
    k = np.sort(k[np.argsort(a[k])[::-1][:n]])
    return (f[0] + _refined_bins(a, k) * (f[1] - f[0])).tolist()


def _refined_bins(a: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Fractional bin of each local maximum k of a: the vertex of the parabola through the log
    amplitudes of bins k - 1, k, k + 1."""
    la, lb, lc = (np.log(np.maximum(a[k + d], 1e-300)) for d in (-1, 0, 1))
    curvature = la - 2.0 * lb + lc  # < 0 at a strict maximum
    return k + np.divide(0.5 * (la - lc), curvature, out=np.zeros_like(la), where=curvature < 0)


# ---- what the experiment's controllers track --------------------------------------------------
@dataclass
class Tracking:
    """A controller's reference and its first input at the controller's sample instants."""

    t: np.ndarray
    reference: np.ndarray
    measured: np.ndarray
    signal: object

    @property
    def error(self) -> np.ndarray:
        return self.reference - self.measured


def _tracking_controllers(exp) -> dict:
    """The controllers with a ``reference`` signal, an input and an output, by name."""
    return {name: ctrl for name, ctrl in exp.controllers.items()
            if getattr(ctrl.config, "reference", None) is not None and ctrl.inputs and ctrl.output_names()}


def tracking(exp, result) -> dict[str, Tracking]:
    """Controllers with a ``reference`` signal and an input; the input is held between its
    sensor's samples, as the controller saw it."""
    out = {}
    for name, ctrl in _tracking_controllers(exp).items():
        signal = ctrl.reference  # as the controller bound it to the rig
        t = result.t(f"controllers/{name}/{ctrl.output_names()[0]}")  # the controller's instants
        key = exp.slot_keys[exp.slots[ctrl.inputs[0]]]
        held = np.searchsorted(result.t(key), t + 0.5 * exp.dt, side="right") - 1
        out[name] = Tracking(t, np.asarray(signal(t), float), result[key][held], signal)
    return out


STAT_UNITS = {"rise_time": "s", "settling_time": "s", "overshoot_pct": "%", "peaks_hz": "Hz"}


def units(exp) -> dict[str, str]:
    """The unit of each series of a run's ``Result`` that has one (``Instrument.unit``):
    ``sensors/<channel>``, ``actuators/<name>`` and the controllers' commands to them
    (``controllers/<name>/<actuator>``); the bus's other signals have none here."""
    out = {f"sensors/{ch}": s.unit() for s in exp.sensors.values() for ch in s.channel_names()}
    out.update({f"actuators/{n}": a.unit() for n, a in exp.actuators.items()})
    out.update({f"controllers/{n}/{port}": out[f"actuators/{port}"] for n, c in exp.controllers.items()
                for port in c.output_names() if f"actuators/{port}" in out})
    return {key: unit for key, unit in out.items() if unit}


TABLE_UNITS = {"attenuation": "%", "reduction": "%", "amplitude_error": "%", "dominant_peak": "Hz"}


def metric_unit(name: str, series_units: dict[str, str]) -> str:
    """The unit of a named metric: its statistic's (s, %, Hz), else that of its channel
    (``vibration.``) or actuator (``effort.``) in ``series_units`` (``units``); of a metric
    table's label (``flexlink.evaluation``, "peak(sensors/tip_accel.y, 3-4 s)"): % for the
    relative ones, Hz for a peak frequency, else its series'; "" if unknown."""
    table = re.match(r"(\w+)\(([^,)]+)", name)
    if table:
        return TABLE_UNITS.get(table.group(1)) or series_units.get(table.group(2).strip(), "")
    family, _, rest = name.partition(".")
    thing, _, stat = rest.rpartition(".")
    if stat in STAT_UNITS:
        return STAT_UNITS[stat]
    key = {"vibration": "sensors", "effort": "actuators"}.get(family)
    return series_units.get(f"{key}/{thing}", "") if key else ""


def labelled(name: str, unit: str) -> str:
    """An axis label: the name and its unit in brackets (the name alone without one)."""
    return f"{name} [{unit}]" if unit else name


def vibration_channels(exp) -> list[str]:
    """Channels of the sensors mounted on a link."""
    return [ch for s in exp.sensors.values() if isinstance(s.config, LinkSensorConfig) for ch in s.channel_names()]


def evaluate(exp, result) -> dict[str, Value]:
    """All metrics of a run (see the module docstring)."""
    out: dict[str, Value] = {}
    settled = []
    for name, track in tracking(exp, result).items():
        if isinstance(track.signal, StepCommand):
            step = step_response(track.t, track.measured, track.signal.amplitude, track.signal.t0)
            out.update({f"step.{name}.{k}": v for k, v in step.items()})
            if not isinstance(step["settling_time"], Undefined):
                settled.append(track.signal.t0 + step["settling_time"])
    for channel in vibration_channels(exp):
        t, y = result.t(f"sensors/{channel}"), result[f"sensors/{channel}"]
        key = f"vibration.{channel}"
        out[f"{key}.rms"], out[f"{key}.peak"] = rms(y), peak(y)
        if settled and t[-1] > max(settled):
            late = y[t >= max(settled)]
            out[f"{key}.residual_rms"], out[f"{key}.residual_peak"] = rms(late), peak(late)
        out[f"{key}.peaks_hz"] = spectral_peaks(*amplitude_spectrum(t, y)) if len(t) > 1 else []
    for name in exp.actuators:
        if f"actuators/{name}" in result.series:  # driven by a controller
            u = result[f"actuators/{name}"]
            out[f"effort.{name}.rms"], out[f"effort.{name}.peak"] = rms(u), peak(u)
    return {k: _finite(v) for k, v in out.items()}


STEP_FIGURES = ("rise_time", "settling_time", "overshoot_pct")  # the keys of ``step_response``
VIBRATION_FIGURES = ("rms", "peak", "residual_rms", "residual_peak", "peaks_hz")
EFFORT_FIGURES = ("rms", "peak")


def names(exp) -> list[str]:
    """Every name ``evaluate`` can give a run of ``exp``, known before it runs (a residual
    figure only appears when a step settles within the run)."""
    steps = [name for name, ctrl in _tracking_controllers(exp).items() if isinstance(ctrl.reference, StepCommand)]
    driven = [name for name, drivers in zip(exp.actuators, exp.layout.drivers) if drivers]
    return ([f"step.{name}.{k}" for name in steps for k in STEP_FIGURES]
            + [f"vibration.{ch}.{k}" for ch in vibration_channels(exp) for k in VIBRATION_FIGURES]
            + [f"effort.{name}.{k}" for name in driven for k in EFFORT_FIGURES])


def series_keys(exp) -> list[str]:
    """The keys of the series a run of ``exp`` records (``Result``): sensor channels,
    controller ports and the commands of the actuators a controller drives."""
    return list(exp.layout.keys) + [f"actuators/{name}" for name, drivers in zip(exp.actuators, exp.layout.drivers)
                                    if drivers]


def unknown_name(name: str, known: list[str], where: str = "the run") -> str:
    """The message for a metric ``name`` that is not one of ``known`` (of ``where``), with the nearest."""
    import difflib

    near = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    families = ", ".join(dict.fromkeys(k.rpartition(".")[0] + ".*" for k in known))
    hint = f"did you mean {near[0]!r}?" if near else f"the run has {families}" if known else "the run has no metrics"
    return f"no metric {name!r} in {where} ({hint})"


def paper_problems(exp, limit: int = 10) -> list[str]:
    """One ``file: paper.<key>: ...`` line for each ``[paper]`` key that names no metric of
    ``exp`` (the first ``limit``, then a count of the rest); ``source``, a text, says where in
    the paper the figures are."""
    known = names(exp)
    wanted = set(known)
    source = exp.scenario.source
    bad = [key for key, value in exp.scenario.paper.items()
           if key not in wanted and not (key == "source" and isinstance(value, str))]
    lines = [f"{source}: paper.{key}: {unknown_name(key, known)}" for key in bad[:limit]]
    if len(bad) > limit:
        lines.append(f"{source}: paper: {len(bad) - limit} more keys that name no metric")
    return lines


def _finite(value: Value) -> Value:
    if isinstance(value, float) and not math.isfinite(value):
        return Undefined(f"not finite ({value})")
    if isinstance(value, list) and not all(math.isfinite(v) for v in value):
        return Undefined("not finite")
    return value


def jsonable(values: dict[str, Value]) -> tuple[dict, dict[str, str]]:
    """(values with ``null`` for the undefined ones, {name: reason}): strict JSON, no NaN."""
    values = {k: _finite(v) for k, v in values.items()}
    return ({k: None if isinstance(v, Undefined) else v for k, v in values.items()},
            {k: v.reason for k, v in values.items() if isinstance(v, Undefined)})


def resolution_warnings(exp, duration: float) -> list[str]:
    """Warnings for a run too short for its spectra to resolve the modes its links report: a
    Hann window of length T has a main lobe 2/T wide on either side, so the first mode needs
    f_1 > 2/T (apart from the static part) and neighbouring modes a spacing above 2/T."""
    out = []
    if not vibration_channels(exp):
        return out
    for name in exp.rig.links:
        hz = np.asarray(analytic_modes(exp.rig, name).hz, float)
        gap = float(np.min(np.concatenate([hz[:1], np.diff(hz)])))
        if duration < 2.0 / gap:
            out.append(f"links.{name}: a {duration:g} s run cannot resolve its modes at "
                       f"{', '.join(f'{f:.3g}' for f in hz)} Hz in a spectrum (needs at least {2.0 / gap:.3g} s)")
    return out


# ---- windows, reductions, spectra (reproductions) -----------------------------------------
WINDOW_STATS = ("rms", "peak", "mean", "mean_abs", "peak_to_peak")


def window(t: np.ndarray, y: np.ndarray, t0: float | None = None, t1: float | None = None):
    """The samples with t0 <= t <= t1 (either bound open when None)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    keep = np.ones(len(t), bool)
    if t0 is not None:
        keep &= t >= t0 - 1e-9
    if t1 is not None:
        keep &= t <= t1 + 1e-9
    return t[keep], y[keep]


def window_stat(t, y, stat: str, t0: float | None = None, t1: float | None = None) -> float | Undefined:
    """``rms``, ``peak`` (largest |y|), ``mean``, ``mean_abs`` (the mean amplitude) or
    ``peak_to_peak`` of y over [t0, t1]."""
    tw, yw = window(t, y, t0, t1)
    if len(yw) == 0:
        span = f"[{t[0]:g}, {t[-1]:g}] s" if len(t) else "no samples"
        return Undefined(f"no samples in [{t0}, {t1}] s (the run covers {span})")
    value = {"rms": rms, "peak": peak, "mean": lambda v: float(np.mean(v)),
             "mean_abs": lambda v: float(np.mean(np.abs(v))),
             "peak_to_peak": lambda v: float(np.ptp(v))}[stat](yw)
    return _finite(value)


def reduction_pct(value: Value, reference: Value) -> float | Undefined:
    """100 (1 - value / reference) [%]: the reduction of a metric against a baseline run, or the
    attenuation between two windows of one run (reference: the earlier window)."""
    for v in (value, reference):
        if isinstance(v, Undefined):
            return v
    if not isinstance(value, (int, float)) or not isinstance(reference, (int, float)):
        return Undefined("a reduction needs two numbers")
    if reference == 0.0:
        return Undefined("the reference value is 0")
    return _finite(100.0 * (1.0 - value / reference))


def amplitude_error_pct(t, y, t_ref, y_ref, t0: float | None = None, t1: float | None = None) -> float | Undefined:
    """The LSM paper's "maximum amplitude error" of an estimate y against the reference y_ref over
    [t0, t1] (the LQE against the true modal coordinates, Figs. 8-9): the largest |y - y_ref|
    relative to the largest |y_ref|, 100 max |y - y_ref| / max |y_ref| [%], at the instants of
    y; the reference must be sampled at each of them (a record rate that is a multiple of the
    estimate's rate), so no interpolation enters the error."""
    tw, yw = window(t, y, t0, t1)
    if len(tw) == 0:
        return Undefined(f"no samples in [{t0}, {t1}] s")
    t_ref, y_ref = np.asarray(t_ref, float), np.asarray(y_ref, float)
    k = np.clip(np.searchsorted(t_ref, tw - 1e-9), 0, max(len(t_ref) - 1, 0))
    missing = int(np.sum(np.abs(t_ref[k] - tw) > 1e-9)) if len(t_ref) else len(tw)
    if missing:
        return Undefined(f"the reference is not sampled at {missing} of the {len(tw)} instants of the estimate")
    scale = peak(y_ref[k])
    if scale == 0.0:
        return Undefined("the reference is 0 over the window")
    return _finite(100.0 * peak(yw - y_ref[k]) / scale)


def welch_psd(t, y, segment: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Welch's power spectral density (f [Hz], P [unit^2/Hz], scipy.signal.welch): Hann
    segments of ``segment`` seconds (default: half the record, so three half-overlapping
    segments), each linearly detrended."""
    import scipy.signal

    y = np.asarray(y, float)
    fs = 1.0 / (t[1] - t[0])
    nperseg = len(y) // 2 if segment is None else int(round(segment * fs))
    return scipy.signal.welch(y, fs=fs, window="hann", nperseg=min(len(y), max(8, nperseg)), detrend="linear")


def _bands(targets: np.ndarray) -> np.ndarray:
    """Edges [Hz] of the band of each (ascending) target frequency: the geometric means between
    neighbours, the outer bands as wide (in log f) as their inner halves; a lone target's band
    spans a factor 2 either side."""
    logs = np.log(targets)
    if len(logs) == 1:
        return np.exp(logs[0] + np.log(2.0) * np.array([-1.0, 1.0]))
    mids = 0.5 * (logs[1:] + logs[:-1])
    return np.exp(np.concatenate([[2 * logs[0] - mids[0]], mids, [2 * logs[-1] - mids[-1]]]))


#: a spectral peak must stand this many times above the higher of its two bases (6 dB)
PEAK_PROMINENCE = 2.0


def nearest_peaks(f: np.ndarray, a: np.ndarray, targets, prominence: float = PEAK_PROMINENCE) -> list:
    """For each target frequency, the spectral peak of a(f) in its band (nearer, in log f, to it
    than to any other target: ``_bands``): the local maximum that stands out most, by the ratio
    of its height to the higher of its two bases (scipy.signal.find_peaks' prominence of log a),
    at least ``prominence``. Returns (frequency [Hz], height) per target, or ``Undefined`` when
    its band holds no such peak. Frequencies are refined between bins by a parabola through the
    log values, as in ``spectral_peaks``. Matching by the nearest frequency, not by position, so
    a missing or extra peak does not shift the others; and by prominence, not height, so a
    resonance wins over the slope of a stronger neighbour's skirt."""
    import scipy.signal

    targets = np.asarray(targets, float)
    order = np.argsort(targets)
    edges = _bands(targets[order])
    a = np.asarray(a, float)
    if len(a) < 3 or not np.any(a > 0):
        return [Undefined("an empty spectrum")] * len(targets)
    k, props = scipy.signal.find_peaks(np.log(np.maximum(a, 1e-300)), prominence=math.log(prominence))
    out: list = [None] * len(targets)
    for j, lo, hi in zip(order, edges[:-1], edges[1:]):
        inside = np.flatnonzero((f[k] >= lo) & (f[k] < hi))
        if len(inside) == 0:
            out[j] = Undefined(f"no spectral peak between {lo:.3g} and {hi:.3g} Hz standing {prominence:g}x above its surroundings")
            continue
        p = k[inside[np.argmax(props["prominences"][inside])]]
        out[j] = (float(f[0] + _refined_bins(a, np.array([p]))[0] * (f[1] - f[0])), float(a[p]))
    return out


def dominant_peaks(f: np.ndarray, a: np.ndarray, k: int, prominence: float = PEAK_PROMINENCE) -> list[float] | Undefined:
    """The frequencies [Hz] of the k highest peaks of a(f), whatever their frequency, ascending
    (a paper's "dominated by the first three modes, 3.3, 19 and 48 Hz" read off its PSD): local
    maxima standing ``prominence`` times above the higher of their bases (as ``nearest_peaks``),
    ranked by height, refined between bins by a parabola through the log values."""
    import scipy.signal

    a = np.asarray(a, float)
    if len(a) < 3 or not np.any(a > 0):
        return Undefined("an empty spectrum")
    p, _ = scipy.signal.find_peaks(np.log(np.maximum(a, 1e-300)), prominence=math.log(prominence))
    if len(p) < k:
        return Undefined(f"the spectrum has {len(p)} peaks standing {prominence:g}x above their surroundings, not {k}")
    p = np.sort(p[np.argsort(a[p])[::-1][:k]])
    return (f[0] + _refined_bins(a, p) * (f[1] - f[0])).tolist()


#: the band either side of a target frequency [relative] in which a resonance peak is sought
#: (the reproductions' one frequency tolerance)
RESONANCE_BAND = 0.05


def frf_h1(t, x, y, segment: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The H1 estimate of the frequency response from x to y sampled at the instants t,
    H(f) = P_xy(f) / P_xx(f) (f [Hz], complex; ``scipy.signal.csd`` / ``welch``), zero-padded
    to 4x the segment. ``segment`` None: one rectangular segment, the whole record, undetrended,
    which is the DFT ratio Y/X itself, exact when the response has died out within the record
    (a finished transient: a sweep and its ring-down); otherwise Hann segments of ``segment``
    seconds, half-overlapping, each linearly detrended (Welch averaging, for a steady random
    excitation)."""
    import scipy.signal

    x, y = np.asarray(x, float), np.asarray(y, float)
    fs = 1.0 / (t[1] - t[0])
    if segment is None:
        opts = dict(window="boxcar", nperseg=len(x), detrend=False)
    else:
        opts = dict(window="hann", nperseg=min(len(x), max(8, int(round(segment * fs)))), detrend="linear")
    nfft = 4 * opts["nperseg"]
    f, pxy = scipy.signal.csd(x, y, fs=fs, nfft=nfft, **opts)
    _, pxx = scipy.signal.welch(x, fs=fs, nfft=nfft, **opts)
    return f, np.divide(pxy, pxx, out=np.full_like(pxy, np.nan), where=pxx > 0)


def frf_at(f: np.ndarray, h: np.ndarray, target: float, peak: bool = False) -> complex | Undefined:
    """The frequency response h(f) at ``target`` [Hz] (interpolated linearly between bins), or
    with ``peak`` its value where |h| is largest within +-``RESONANCE_BAND`` of it (the resonance
    as read off a plot)."""
    if not f[0] <= target <= f[-1]:
        return Undefined(f"{target:g} Hz is outside the estimate's {f[0]:g}-{f[-1]:g} Hz")
    if not peak:
        return complex(np.interp(target, f, h.real) + 1j * np.interp(target, f, h.imag))
    inside = np.flatnonzero((f >= target * (1 - RESONANCE_BAND)) & (f <= target * (1 + RESONANCE_BAND))
                            & np.isfinite(h))
    if len(inside) == 0:
        return Undefined(f"no frequency bin within {100 * RESONANCE_BAND:g} % of {target:g} Hz")
    return complex(h[inside[np.argmax(np.abs(h[inside]))]])


# ---- simulated vs paper ---------------------------------------------------------------------
def error_pct(ours: Value, paper) -> float | list[float | None] | None:
    """100 (ours / paper - 1); for lists of frequencies, each paper value against the nearest of
    ours (not position by position); None where it has no meaning."""
    scalar = (int, float)
    if isinstance(ours, scalar) and isinstance(paper, scalar) and paper:
        return 100.0 * (ours / paper - 1.0)
    if isinstance(ours, list) and isinstance(paper, list) and ours and all(isinstance(b, scalar) and b for b in paper):
        return [100.0 * (min(ours, key=lambda a: abs(a - b)) / b - 1.0) for b in paper]
    return None


@dataclass(frozen=True)
class PaperRow:
    """A metric beside the paper's figure: either may be missing (None); ``error_pct`` as
    ``error_pct`` gives it."""

    metric: str
    simulated: Value | None
    paper: object
    error_pct: float | list[float | None] | None


def paper_rows(metrics: dict[str, Value], paper: dict) -> list[PaperRow]:
    """Every metric and every paper figure, the metrics first (data; the front ends format it)."""
    names = list(metrics) + [k for k in paper if k not in metrics]
    return [PaperRow(k, metrics.get(k), paper.get(k), error_pct(metrics[k], paper[k]) if k in metrics and k in paper else None)
            for k in names]

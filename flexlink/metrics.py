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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

from flexlink.instruments.sensors import LinkSensorConfig
from flexlink.signals import Step

RISE_BAND = (0.1, 0.9)
SETTLING_BAND = 0.02
N_PEAKS = 3
# spectral peaks below this share of the largest are ignored (the Hann window's highest side
# lobe is at -31.5 dB = 2.7 %)
PEAK_FLOOR = 0.05

Value = float | list[float] | None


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
        return {"rise_time": None, "settling_time": None, "overshoot_pct": None}
    t, s = t[after] - t0, (y[after] - y0) / (target - y0)
    lo, hi = (_first_crossing(t, s, level) for level in RISE_BAND)
    outside = np.flatnonzero(np.abs(s - 1.0) > SETTLING_BAND)
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(s) - 1:
        settling = None
    else:
        k = outside[-1]
        level = 1.0 + math.copysign(SETTLING_BAND, s[k] - 1.0)
        settling = float(t[k] + (level - s[k]) / (s[k + 1] - s[k]) * (t[k + 1] - t[k]))
    return {
        "rise_time": None if lo is None or hi is None else hi - lo,
        "settling_time": settling,
        "overshoot_pct": 100.0 * max(0.0, float(s.max()) - 1.0),
    }


# ---- vibration ------------------------------------------------------------------------------
def rms(y: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(y))))


def peak(y: np.ndarray) -> float:
    return float(np.max(np.abs(y)))


def amplitude_spectrum(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided amplitude spectrum (f [Hz], A) of the linearly detrended, Hann-windowed
    signal, scaled so that a sine of amplitude a on a frequency bin shows A = a."""
    y = np.asarray(y, float)
    window = np.hanning(len(y))
    spectrum = np.fft.rfft(scipy.signal.detrend(y) * window)
    return np.fft.rfftfreq(len(y), t[1] - t[0]), 2.0 * np.abs(spectrum) / window.sum()


def spectral_peaks(f: np.ndarray, a: np.ndarray, n: int = N_PEAKS) -> list[float]:
    """Frequencies of the n largest local maxima of the spectrum above ``PEAK_FLOOR`` of the
    largest, ascending; each refined between bins by a parabola through the log amplitudes."""
    if len(a) < 3 or a.max() <= 0.0:
        return []
    k, _ = scipy.signal.find_peaks(a, height=PEAK_FLOOR * a.max())
    k = np.sort(k[np.argsort(a[k])[::-1][:n]])
    la, lb, lc = (np.log(np.maximum(a[k + d], 1e-300)) for d in (-1, 0, 1))
    curvature = la - 2.0 * lb + lc  # < 0 at a strict maximum
    offset = np.divide(0.5 * (la - lc), curvature, out=np.zeros_like(la), where=curvature < 0)
    return ((k + offset) * (f[1] - f[0])).tolist()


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


def tracking(exp, result) -> dict[str, Tracking]:
    """Controllers with a ``reference`` signal and an input; the input is held between its
    sensor's samples, as the controller saw it."""
    out = {}
    for name, ctrl in exp.controllers.items():
        signal = getattr(ctrl.config, "reference", None)
        if signal is None or not ctrl.inputs or not ctrl.output_names():
            continue
        t = result.t(f"controllers/{name}/{ctrl.output_names()[0]}")  # the controller's instants
        key = exp.slot_keys[exp.slots[ctrl.inputs[0]]]
        held = np.searchsorted(result.t(key), t + 0.5 * exp.dt, side="right") - 1
        out[name] = Tracking(t, np.asarray(signal(t), float), result[key][held], signal)
    return out


def vibration_channels(exp) -> list[str]:
    """Channels of the sensors mounted on a link."""
    return [ch for s in exp.sensors.values() if isinstance(s.config, LinkSensorConfig) for ch in s.channel_names()]


def evaluate(exp, result) -> dict[str, Value]:
    """All metrics of a run (see the module docstring)."""
    out: dict[str, Value] = {}
    settled = []
    for name, track in tracking(exp, result).items():
        if isinstance(track.signal, Step):
            step = step_response(track.t, track.measured, track.signal.amplitude, track.signal.t0)
            out.update({f"step.{name}.{k}": v for k, v in step.items()})
            if step["settling_time"] is not None:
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
    return out


# ---- simulated vs paper ---------------------------------------------------------------------
def _text(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:.4g}" for v in value) + "]"
    return f"{value:.4g}"


def _error_pct(ours, paper) -> str:
    """100 (ours / paper - 1), elementwise for lists of equal length; "" where it has no meaning."""
    scalar = (int, float)
    if isinstance(ours, scalar) and isinstance(paper, scalar) and paper:
        return f"{100.0 * (ours / paper - 1.0):+.3g}"
    if isinstance(ours, list) and isinstance(paper, list) and len(ours) == len(paper) and all(paper):
        return "[" + ", ".join(f"{100.0 * (a / b - 1.0):+.3g}" for a, b in zip(ours, paper)) + "]"
    return ""


def comparison(metrics: dict[str, Value], paper: dict) -> list[tuple[str, str, str, str]]:
    """Rows (metric, simulated, paper, error %) of every metric and every paper figure, as text."""
    names = list(metrics) + [k for k in paper if k not in metrics]
    return [(k, _text(metrics.get(k)), _text(paper.get(k)),
             _error_pct(metrics[k], paper[k]) if k in metrics and k in paper else "") for k in names]

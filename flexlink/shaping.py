"""Reference shaping: input shapers (impulse sequences) and the Butterworth command filter.

Input shaping (Singer & Seering 1990; Mohamed 2005 section 3.2.1): convolving a command with a
sequence of impulses A_i at t_i whose vibration cancels on a mode (omega_n, zeta) of
G(s) = omega_n^2 / (s^2 + 2 zeta omega_n s + omega_n^2) (Mohamed 2005 eq. 6). With
K = exp(-zeta pi / sqrt(1 - zeta^2)) and the damped half period T = pi / omega_d:

* ZV (eq. 10):   A = [1, K] / (1 + K),                     t = [0, T]
* ZVD (eq. 12):  A = [1, 2K, K^2] / (1 + K)^2,             t = [0, T, 2T]
* ZVDD (eq. 13): A = [1, 3K, 3K^2, K^3] / (1 + K)^3,       t = [0, T, 2T, 3T]

i.e. the binomial coefficients of (1 + K z)^n / (1 + K)^n: n = 1 zeroes the residual vibration
V (eq. 9), n = 2 also dV/domega (eq. 11), n = 3 the second derivative. A shaper for several
modes is the convolution of the single-mode ones (section 3.2.1, last paragraph). For a digital
controller the impulse times are rounded to the nearest sample instant (section 4.2).

Command filtering (section 3.2.2): an n-th order Butterworth low-pass, discretised at the
controller rate (scipy.signal.butter with ``fs``, i.e. the bilinear transform with prewarping).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: shaper name -> number of derivatives of the residual vibration set to zero, plus one
ORDERS = {"zv": 1, "zvd": 2, "zvdd": 3}


@dataclass(frozen=True)
class Shaper:
    """An impulse sequence: amplitudes A_i (summing to 1) at times t_i [s], ascending from 0."""

    amplitudes: np.ndarray
    times: np.ndarray

    def convolve(self, other: Shaper) -> Shaper:
        """The sequence whose response is this one's applied to the other's (multi-mode shapers)."""
        a = np.outer(self.amplitudes, other.amplitudes).ravel()
        t = np.add.outer(self.times, other.times).ravel()
        return _merged(a, t)

    def rounded(self, period: float) -> Shaper:
        """Impulse times moved to the nearest multiple of the sample period; impulses landing
        on the same instant are merged."""
        return _merged(self.amplitudes, np.round(self.times / period) * period)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def residual_vibration(self, omega_n: float, zeta: float = 0.0) -> float:
        """V / V_unshaped of Mohamed 2005 eq. 9 on the mode (omega_n, zeta): the amplitude of the
        vibration after the last impulse relative to that of a single unit impulse."""
        wd = omega_n * math.sqrt(1.0 - zeta**2)
        decay = np.exp(-zeta * omega_n * (self.duration - self.times))
        v1 = np.sum(self.amplitudes * decay * np.cos(wd * self.times))
        v2 = np.sum(self.amplitudes * decay * np.sin(wd * self.times))
        return float(math.hypot(v1, v2))


def _merged(amplitudes: np.ndarray, times: np.ndarray) -> Shaper:
    order = np.argsort(times, kind="stable")
    t, a = times[order], amplitudes[order]
    unique, first = np.unique(t, return_index=True)
    return Shaper(np.add.reduceat(a, first), unique)


def single_mode(kind: str, frequency_hz: float, zeta: float = 0.0) -> Shaper:
    """ZV, ZVD or ZVDD shaper (Mohamed 2005 eq. 10, 12, 13) for one mode of natural frequency
    ``frequency_hz`` and damping ratio ``zeta``."""
    from scipy.special import comb

    if kind not in ORDERS:
        raise ValueError(f"unknown shaper {kind!r} (one of {', '.join(ORDERS)})")
    if not frequency_hz > 0 or not 0.0 <= zeta < 1.0:
        raise ValueError(f"a shaper needs frequency > 0 and 0 <= damping < 1, got {frequency_hz:g} Hz, {zeta:g}")
    n = ORDERS[kind]
    K = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta**2))
    half_period = math.pi / (2.0 * math.pi * frequency_hz * math.sqrt(1.0 - zeta**2))
    i = np.arange(n + 1)
    return Shaper(comb(n, i) * K**i / (1.0 + K) ** n, i * half_period)


def multi_mode(kind: str, frequencies_hz, damping) -> Shaper:
    """The convolution of one ``kind`` shaper per mode."""
    out = Shaper(np.ones(1), np.zeros(1))
    for f, z in zip(frequencies_hz, damping, strict=True):
        out = out.convolve(single_mode(kind, f, z))
    return out


def butterworth(order: int, cutoff_hz: float, rate: float) -> np.ndarray:
    """Second-order sections of the discrete n-th order Butterworth low-pass at ``rate`` [Hz]."""
    import scipy.signal

    if not 0.0 < cutoff_hz < 0.5 * rate:
        raise ValueError(f"cutoff {cutoff_hz:g} Hz must lie between 0 and the Nyquist frequency {0.5 * rate:g} Hz")
    return scipy.signal.butter(order, cutoff_hz, btype="low", fs=rate, output="sos")


class StepResponse:
    """y[k], k >= 0, of a filter's unit-step response by sample index: scipy.signal.sosfilt of
    a unit step, extended (doubling, the filter state carried over) as later samples are asked
    for, so a controller reading one sample per tick costs O(1) on average."""

    def __init__(self, sos: np.ndarray):
        self.sos = sos
        self.y = np.empty(0)
        self.state = np.zeros((sos.shape[0], 2))

    def __call__(self, k: np.ndarray) -> np.ndarray:
        k = np.asarray(k, dtype=int)
        self._extend(int(k.max(initial=0)) + 1)
        return self.y[k]

    def at(self, k: int) -> float:
        """y[k] for one index k >= 0."""
        self._extend(k + 1)
        return self.y.item(k)

    def _extend(self, need: int) -> None:
        import scipy.signal

        if need > len(self.y):
            more = max(need, 2 * len(self.y), 1024) - len(self.y)
            y, self.state = scipy.signal.sosfilt(self.sos, np.ones(more), zi=self.state)
            self.y = np.concatenate([self.y, y])

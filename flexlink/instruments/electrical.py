"""Signal conditioning between a transducer and the controller, applied sample by sample.

Order: gain -> first-order high-pass -> first-order low-pass -> offset -> Gaussian noise ->
saturation -> ADC quantisation. The high-pass models e.g. the PVDF film with a voltage
follower, corner 1/(2 pi R C) (the LSM paper, "Modal Sensor Output Gains"); the gain models e.g. the
x30 amplifier of the 3-PRR paper's section 6 or the constants K_s, K_a of Mohamed 2005 eqs. 1-2.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

NOISE_BLOCK = 1024  # noise samples drawn at a time for a scalar channel

Positive = Annotated[float, Field(gt=0)]


def _ordered(pair: tuple[float, float] | None, name: str) -> None:
    if pair is not None and not pair[0] < pair[1]:
        raise ValueError(f"{name} must be (min, max) with min < max, got {pair}")


class ElectricalChain(BaseModel):
    """Configuration of one sensor's conditioning chain; every stage defaults to neutral.

    ``noise_std`` is in output units; ``adc_range`` (min, max) and ``adc_bits`` go together.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    gain: float = 1.0
    offset: float = 0.0
    noise_std: Annotated[float, Field(ge=0)] = 0.0
    highpass_hz: Positive | None = None
    lowpass_hz: Positive | None = None
    adc_range: tuple[float, float] | None = None
    adc_bits: Annotated[int, Field(ge=1, le=32)] | None = None
    saturation: tuple[float, float] | None = None

    @model_validator(mode="after")
    def _consistent(self):
        _ordered(self.adc_range, "adc_range")
        _ordered(self.saturation, "saturation")
        if (self.adc_range is None) != (self.adc_bits is None):
            raise ValueError("adc_range and adc_bits must be given together")
        return self

    def realise(self, fs: float, rng: np.random.Generator) -> RealisedChain:
        """Runtime chain sampled at ``fs`` [Hz], drawing its noise from ``rng``."""
        return RealisedChain(self, fs, rng)


class _FirstOrder:
    """First-order section y[n] = b0 x[n] + b1 x[n-1] - a1 y[n-1], state kept between calls.

    Bilinear transform prewarped at the corner: with a = tan(pi fc / fs),
    low-pass wc/(s + wc) -> b0 = b1 = a/(1+a); high-pass s/(s + wc) -> b0 = -b1 = 1/(1+a);
    both a1 = (a - 1)/(1 + a). The digital response equals the analogue one at DC, at the corner
    (|H| = 1/sqrt 2) and at Nyquist (the analogue value at infinity).
    """

    def __init__(self, fc: float, fs: float, highpass: bool):
        if not fc < fs / 2.0:
            raise ValueError(f"filter corner {fc} Hz must be below the Nyquist frequency {fs / 2} Hz")
        a = math.tan(math.pi * fc / fs)
        self.b0, self.b1 = (1.0 / (1.0 + a), -1.0 / (1.0 + a)) if highpass else (a / (1.0 + a),) * 2
        self.a1 = (a - 1.0) / (1.0 + a)
        self.reset()

    def reset(self) -> None:
        self.x1 = 0.0
        self.y1 = 0.0

    def __call__(self, x):
        y = self.b0 * x + self.b1 * self.x1 - self.a1 * self.y1
        self.x1, self.y1 = x, y
        return y


class RealisedChain:
    """A conditioning chain at sample rate ``fs``; call it once per sample with a value or a
    vector of channels (processed element-wise, each channel with its own filter state)."""

    def __init__(self, config: ElectricalChain, fs: float, rng: np.random.Generator):
        if not fs > 0:
            raise ValueError(f"sample rate fs must be > 0, got {fs}")
        self.config = config
        self.fs = fs
        self.rng = rng
        self._filters = [
            _FirstOrder(fc, fs, highpass)
            for fc, highpass in ((config.highpass_hz, True), (config.lowpass_hz, False))
            if fc is not None
        ]
        self.neutral = config == ElectricalChain()
        if config.adc_bits is not None:
            lo, hi = config.adc_range
            self.lsb = (hi - lo) / 2**config.adc_bits
        self._scalar = self._scalar_path()

    def reset(self) -> None:
        """Zero the filter states (the noise generator runs on)."""
        for f in self._filters:
            f.reset()

    def __call__(self, x):
        if self.neutral:
            return x
        if np.ndim(x) == 0:
            return self._scalar(float(x))
        return self._vector(x)

    def path(self, channels: int) -> Callable[[float], float] | Callable[[np.ndarray], np.ndarray] | None:
        """The chain for a sensor of ``channels`` channels, as the loop calls it at every
        sample: a function of a float for one channel, of an array for several; None when
        the chain is neutral (every stage a no-op)."""
        if self.neutral:
            return None
        return self._scalar if channels == 1 else self._vector

    def affine(self) -> tuple[float, float] | None:
        """(gain, offset) when the chain is y = gain x + offset + noise, with no filter,
        saturation or ADC, so that it can act on a matrix product's rows; None otherwise."""
        c = self.config
        if self._filters or c.saturation is not None or c.adc_bits is not None:
            return None
        return c.gain, c.offset

    def _vector(self, x: np.ndarray) -> np.ndarray:
        c = self.config
        y = c.gain * np.asarray(x, dtype=float)
        for f in self._filters:
            y = f(y)
        y = y + c.offset
        if c.noise_std > 0:
            y = y + self.rng.normal(0.0, c.noise_std, size=y.shape)
        if c.saturation is not None:
            y = np.clip(y, *c.saturation)
        if c.adc_bits is not None:
            y = self._quantise(y)
        return y

    def _scalar_path(self) -> Callable[[float], float]:
        """The same stages in float arithmetic (a single channel, once per sample instant), on
        the stage constants held by the function; the noise is drawn from the generator in
        blocks, which gives the same sequence."""
        c = self.config
        gain, offset, filters, saturation = c.gain, c.offset, self._filters, c.saturation
        noise = _noise_stream(self.rng, c.noise_std).__next__ if c.noise_std > 0 else None
        quantise = self._quantise_float if c.adc_bits is not None else None

        def scalar(x: float) -> float:
            y = gain * x
            for f in filters:
                y = f(y)
            y = y + offset
            if noise is not None:
                y = y + noise()
            if saturation is not None:
                y = min(max(y, saturation[0]), saturation[1])
            if quantise is not None:
                y = quantise(y)
            return y

        return scalar

    def _quantise(self, y):
        """Mid-tread ADC: codes k = 0 .. 2^bits - 1 at min + k LSB, LSB = (max - min) / 2^bits;
        for a symmetric range the levels are the integer multiples of LSB, zero included."""
        lo, _ = self.config.adc_range
        k = np.clip(np.round((y - lo) / self.lsb), 0, 2**self.config.adc_bits - 1)
        return lo + k * self.lsb

    def _quantise_float(self, y: float) -> float:
        """``_quantise`` in float arithmetic (round half to even, as numpy rounds; a value that
        is not finite clipped as numpy clips it)."""
        lo, _ = self.config.adc_range
        v = (y - lo) / self.lsb
        k = min(max(round(v) if math.isfinite(v) else v, 0), 2**self.config.adc_bits - 1)
        return lo + k * self.lsb


def _noise_stream(rng: np.random.Generator, std: float) -> Iterator[float]:
    """Gaussian samples of ``std`` drawn from ``rng`` in blocks of ``NOISE_BLOCK``: the sequence
    that one draw per sample gives."""
    while True:
        yield from rng.normal(0.0, std, size=NOISE_BLOCK).tolist()


def noise_rows(chains: list[tuple[RealisedChain | None, int]]) -> Iterator[list[float]]:
    """The noise of several chains side by side, a row (a list of floats) per sample: chain j's
    ``channels`` columns drawn from its own generator in blocks of ``NOISE_BLOCK`` samples (the
    sequence its per-sample draws give), zeros for a chain without noise (or None)."""
    while True:
        yield from np.hstack([
            chain.rng.normal(0.0, chain.config.noise_std, size=(NOISE_BLOCK, channels))
            if chain is not None and chain.config.noise_std > 0 else np.zeros((NOISE_BLOCK, channels))
            for chain, channels in chains]).tolist()


class Amplifier(BaseModel):
    """An actuator's power amplifier between the D/A's held command and the actuator: a
    low-pass of ``order`` 1, 1 / (1 + s / w_c), or 2, w_c^2 / (s^2 + 2 damping w_c s + w_c^2),
    w_c = 2 pi ``bandwidth_hz`` (e.g. a high-voltage PZT amplifier's small-signal bandwidth,
    the 3-PRR paper's D/A to amplifier low-pass), and a slew-rate limit [command units / s] on its
    output (first order or no low-pass). Every stage off by default."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    bandwidth_hz: Positive | None = None
    order: Literal[1, 2] = 1
    damping: Positive = 0.7071067811865476
    slew_rate: Positive | None = None

    @model_validator(mode="after")
    def _slew_first_order(self):
        if self.slew_rate is not None and self.bandwidth_hz is not None and self.order == 2:
            raise ValueError("slew_rate applies to a first-order amplifier (or one without bandwidth_hz)")
        return self

    @property
    def neutral(self) -> bool:
        return self.bandwidth_hz is None and self.slew_rate is None

    def realise(self) -> RealisedAmplifier:
        return RealisedAmplifier(self)


class RealisedAmplifier:
    """The amplifier between sample instants: called at each instant t with the new command u,
    it returns the output to apply until the next instant.

    The low-pass x' = A x + B u, y = C x is advanced exactly over the interval h since the last
    instant under the command held there (zero-order hold: expm of [[A, B], [0, 0]] h), and
    the output applied is the mean of y over the coming interval under u, C (int_0^h e^{As} ds
    x + int_0^h int_0^s e^{Ar} B dr ds u) / h, with h the last interval (exact for one clock):
    the structure gets the amplifier's exact impulse per interval, and no extra hold lag.
    The slew limit caps the output's change per interval at slew_rate h (the first-order
    state with it). Starts at rest."""

    def __init__(self, config: Amplifier):
        self.config = config
        if config.bandwidth_hz is None:
            self.A = np.zeros((0, 0))
        else:
            w = 2.0 * math.pi * config.bandwidth_hz
            self.A = (np.array([[-w]]) if config.order == 1
                      else np.array([[0.0, 1.0], [-w * w, -2.0 * config.damping * w]]))
        n = len(self.A)
        self.B = np.zeros(n)
        if n:
            self.B[-1] = -self.A[-1, 0]  # unit DC gain: w (first order), w^2 (second order)
        self.C = np.zeros(n)
        if n:
            self.C[0] = 1.0
        self._maps: dict[float, tuple] = {}
        self.reset()

    def reset(self) -> None:
        self.x = np.zeros(len(self.A))
        self.t = None
        self.u = 0.0
        self.h = 0.0
        self.y = self.y_last = 0.0

    def _map(self, h: float) -> tuple:
        """(Phi, Gamma, mean state row, mean input gain) of an interval h."""
        import scipy.linalg

        key = round(h, 15)
        if key not in self._maps:
            n = len(self.A)
            M = np.zeros((2 * (n + 1), 2 * (n + 1)))
            M[:n, :n], M[:n, n] = self.A * h, self.B * h
            M[: n + 1, n + 1:] = np.eye(n + 1) * h
            E = scipy.linalg.expm(M)
            integral = E[: n + 1, n + 1:]  # int_0^h exp([[A, B], [0, 0]] s) ds
            self._maps[key] = (E[:n, :n], E[:n, n], self.C @ integral[:n, :n] / h, self.C @ integral[:n, n] / h)
        return self._maps[key]

    def __call__(self, t: float, u: float) -> float:
        if self.t is not None and t > self.t:  # a new instant (a call at the same t replaces its command)
            self.h, self.y_last = t - self.t, self.y
            if len(self.A):
                Phi, Gamma, _, _ = self._map(self.h)
                self.x = Phi @ self.x + Gamma * self.u
        self.t, self.u = t, u
        if self.h == 0.0:  # the first instant: at rest (the interval to come is not known yet)
            y = float(self.C @ self.x) if len(self.A) else (self.y if self.config.slew_rate is not None else u)
        elif not len(self.A):
            y = u
        else:
            _, _, row, gain = self._map(self.h)
            y = float(row @ self.x + gain * u)
        if self.config.slew_rate is not None and self.h > 0.0:
            step = self.config.slew_rate * self.h
            y = min(max(y, self.y_last - step), self.y_last + step)
            if len(self.A):
                self.x[0] = min(max(self.x[0], self.y_last - step), self.y_last + step)
        self.y = y
        return y

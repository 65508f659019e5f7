"""Time signals for references and excitations.

Each signal is a frozen pydantic model tagged by ``kind``; calling it with a time ``t`` [s]
(a float or a numpy array) returns the value(s). A scenario writes one as a TOML table, e.g.
``{kind = "chirp", f0_hz = 1, f1_hz = 1000, duration = 30}`` (the MFC excitation of seed 003).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Annotated, ClassVar, Literal, Union

import numpy as np
import scipy.signal
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, model_validator

Positive = Annotated[float, Field(gt=0)]
Frequency = Annotated[float, Field(ge=0)]


class _Signal(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    def __call__(self, t):
        """Value at time(s) ``t``: a float for a scalar time, an array for an array of times."""
        if type(t) is float and self._scalar is not None:  # the loop's per-sample call
            return self._scalar(t)
        y = self._evaluate(np.asarray(t, dtype=float))
        return float(y) if y.ndim == 0 else y

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    # the same arithmetic as ``_evaluate`` on one float, without numpy's overhead (optional)
    _scalar: ClassVar[Callable[[float], float] | None] = None


class Constant(_Signal):
    """y = value."""

    kind: Literal["constant"]
    value: float = 0.0

    def _evaluate(self, t):
        return np.full_like(t, self.value)

    def _scalar(self, t):
        return self.value


class Step(_Signal):
    """y = amplitude for t >= t0, else 0."""

    kind: Literal["step"]
    amplitude: float = 1.0
    t0: float = 0.0

    def _evaluate(self, t):
        return np.where(t >= self.t0, self.amplitude, 0.0)

    def _scalar(self, t):
        return self.amplitude if t >= self.t0 else 0.0


class Ramp(_Signal):
    """Rises linearly from 0 at t0 to ``final_value`` at t0 + duration, then holds."""

    kind: Literal["ramp"]
    final_value: float = 1.0
    duration: Positive
    t0: float = 0.0

    @property
    def slope(self) -> float:
        return self.final_value / self.duration

    def _evaluate(self, t):
        return self.slope * np.clip(t - self.t0, 0.0, self.duration)


class Sine(_Signal):
    """y = offset + amplitude sin(2 pi f t + phase), phase in rad."""

    kind: Literal["sine"]
    amplitude: float = 1.0
    frequency_hz: Frequency
    phase: float = 0.0
    offset: float = 0.0

    def _evaluate(self, t):
        return self.offset + self.amplitude * np.sin(2.0 * math.pi * self.frequency_hz * t + self.phase)


class SumOfSines(_Signal):
    """y = offset + sum_k A_k sin(2 pi f_k t + phase_k); phases default to 0."""

    kind: Literal["sum_of_sines"]
    amplitudes: Annotated[list[float], Field(min_length=1)]
    frequencies_hz: Annotated[list[Frequency], Field(min_length=1)]
    phases: list[float] | None = None
    offset: float = 0.0

    @model_validator(mode="after")
    def _lengths(self):
        n = len(self.amplitudes)
        if len(self.frequencies_hz) != n or (self.phases is not None and len(self.phases) != n):
            raise ValueError("amplitudes, frequencies_hz and phases must have the same length")
        return self

    def _evaluate(self, t):
        phases = self.phases if self.phases is not None else [0.0] * len(self.amplitudes)
        y = np.full_like(t, self.offset)
        for a, f, p in zip(self.amplitudes, self.frequencies_hz, phases):
            y = y + a * np.sin(2.0 * math.pi * f * t + p)
        return y


class Chirp(_Signal):
    """Swept sine y = amplitude sin(theta(t - t0)) on [t0, t0 + duration], 0 outside.

    theta is scipy.signal.chirp's phase: linear 2 pi (f0 t + (f1 - f0) t^2 / (2 T)), logarithmic
    2 pi f0 T / ln(f1/f0) ((f1/f0)^(t/T) - 1). Seed 003 sweeps 1 Hz to 1 kHz over 30 s.
    """

    kind: Literal["chirp"]
    f0_hz: Frequency
    f1_hz: Frequency
    duration: Positive
    amplitude: float = 1.0
    method: Literal["linear", "logarithmic"] = "linear"
    t0: float = 0.0

    @model_validator(mode="after")
    def _log_frequencies(self):
        if self.method == "logarithmic" and (self.f0_hz <= 0 or self.f1_hz <= 0):
            raise ValueError("a logarithmic chirp needs f0_hz > 0 and f1_hz > 0")
        return self

    def _evaluate(self, t):
        tau = t - self.t0
        inside = (tau >= 0.0) & (tau <= self.duration)
        # phi = -90 deg turns scipy's cos(theta) into sin(theta): the sweep starts from zero.
        y = scipy.signal.chirp(tau, self.f0_hz, self.duration, self.f1_hz, method=self.method, phi=-90.0)
        return np.where(inside, self.amplitude * y, 0.0)


class PointToPoint(_Signal):
    """Rest-to-rest move from ``start`` to ``end`` over [t0, t0 + duration]:
    y = start + (end - start)(10 s^3 - 15 s^4 + 6 s^5), s = (t - t0)/duration clipped to [0, 1],
    the quintic with zero velocity and acceleration at both ends (the fifth-order spline time
    profile of seed 002's Cartesian moves)."""

    kind: Literal["point_to_point"]
    start: float = 0.0
    end: float
    duration: Positive
    t0: float = 0.0

    def _evaluate(self, t):
        s = np.clip((t - self.t0) / self.duration, 0.0, 1.0)
        return self.start + (self.end - self.start) * s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


Signal = Annotated[
    Union[Constant, Step, Ramp, Sine, SumOfSines, Chirp, PointToPoint], Field(discriminator="kind")
]

_SIGNAL = TypeAdapter(Signal)


def parse_signal(data: dict) -> Signal:
    """Validate a mapping such as ``{"kind": "step", "amplitude": 2}`` into its signal model."""
    return _SIGNAL.validate_python(data)

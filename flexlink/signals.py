"""Time signals for references and excitations.

Each signal is a frozen pydantic model tagged by ``kind``; calling it with a time ``t`` [s]
(a float or a numpy array) returns the value(s). A scenario writes one as a TOML table, e.g.
``{kind = "chirp", f0_hz = 1, f1_hz = 1000, duration = 30}`` (the MFC excitation of the tube paper).
A signal whose design comes from the model or the sample grid (a shaped or low-pass filtered
step) is ``bind``-ed by the controller that uses it to the built rig and its rate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cached_property
from typing import Annotated, ClassVar, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, model_validator

from flexlink import shaping
from flexlink.instruments.base import InstrumentError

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

    def scalar(self) -> Callable[[float], float]:
        """The signal as a function of one float time, as a controller calls it at every sample."""
        return self if self._scalar is None else self._scalar

    def bind(self, rig, rate: float) -> _Signal:
        """The signal as a controller sampling it at ``rate`` [Hz] on the built ``rig`` uses it
        (design values taken from the model, times on the sample grid); default: itself."""
        return self


class Constant(_Signal):
    """y = value."""

    kind: Literal["constant"]
    value: float = 0.0

    def _evaluate(self, t):
        return np.full_like(t, self.value)

    def _scalar(self, t):
        return self.value


class StepCommand(_Signal):
    """A command that moves from 0 to ``amplitude``, starting at ``t0``: the step metrics
    (``flexlink.metrics``) measure the response against this underlying step."""

    amplitude: float = 1.0
    t0: float = 0.0


class Step(StepCommand):
    """y = amplitude for t >= t0, else 0."""

    kind: Literal["step"]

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
    2 pi f0 T / ln(f1/f0) ((f1/f0)^(t/T) - 1). The tube paper sweeps 1 Hz to 1 kHz over 30 s.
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
        import scipy.signal

        tau = t - self.t0
        inside = (tau >= 0.0) & (tau <= self.duration)
        # phi = -90 deg turns scipy's cos(theta) into sin(theta): the sweep starts from zero.
        y = scipy.signal.chirp(tau, self.f0_hz, self.duration, self.f1_hz, method=self.method, phi=-90.0)
        return np.where(inside, self.amplitude * y, 0.0)


class PointToPoint(_Signal):
    """Rest-to-rest move from ``start`` to ``end`` over [t0, t0 + duration]:
    y = start + (end - start)(10 s^3 - 15 s^4 + 6 s^5), s = (t - t0)/duration clipped to [0, 1],
    the quintic with zero velocity and acceleration at both ends (the fifth-order spline time
    profile of the LSM paper's Cartesian moves)."""

    kind: Literal["point_to_point"]
    start: float = 0.0
    end: float
    duration: Positive
    t0: float = 0.0

    def _evaluate(self, t):
        s = np.clip((t - self.t0) / self.duration, 0.0, 1.0)
        return self.start + (self.end - self.start) * s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


# ---- shaped and filtered steps (Mohamed 2005 sections 3.2, 4.2) ----------------------------------
# an instant on the sample grid compared with a time accumulated in floating point
_TIME_TOLERANCE = 1e-9


def _model_modes(rig, link: str | None, n: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies [Hz] and damping ratios of the first n in-plane bending modes of a link of
    the built rig (``Rig.bending_modes``); the link may be omitted when the rig has one."""
    if link is None:
        if len(rig.links) != 1:
            raise ValueError(f"from_model: the rig has links {', '.join(rig.links)}: name one with link = ...")
        link = next(iter(rig.links))
    if link not in rig.links:
        raise ValueError(f"link: no link {link!r} (links: {', '.join(rig.links)})")
    modes, bending = rig.bending_modes(link)
    idx = bending[: n or rig.scenario.links[link].modes]
    return modes.hz[idx], modes.damping_ratio[idx]


class _FromModel(StepCommand):
    """Design values given, or taken from the model's modes of ``link`` when bound
    (``from_model = true``), scaled by 1 + ``frequency_error`` (Mohamed 2005's robustness case:
    +0.3). ``sample_rate`` [Hz] is the controller's, set when bound."""

    from_model: bool = False
    link: str | None = None
    frequency_error: Annotated[float, Field(gt=-1)] = 0.0
    sample_rate: Positive | None = None

    def _unbound(self) -> None:
        if self.from_model:
            raise ValueError(f"a {self.kind} with from_model = true takes its design from a rig: bind it first")


class ShapedStep(_FromModel):
    """The step convolved with a ZV, ZVD or ZVDD shaper (``flexlink.shaping``, Mohamed 2005
    eq. 10-13) for each mode of ``frequencies_hz`` with ``damping`` (default 0); impulse times
    on the sample grid of ``sample_rate`` when it is set."""

    kind: Literal["shaped_step"]
    shaper: Literal["zv", "zvd", "zvdd"] = "zvdd"
    frequencies_hz: Annotated[list[Positive], Field(min_length=1)] | None = None
    damping: list[Annotated[float, Field(ge=0, lt=1)]] | None = None
    modes: Annotated[int, Field(ge=1)] | None = None  # from_model: how many (default: the link's)

    @model_validator(mode="after")
    def _design(self):
        if self.from_model == (self.frequencies_hz is not None):
            raise ValueError("give frequencies_hz or from_model = true (one of them)")
        if self.damping is not None and (self.frequencies_hz is None or len(self.damping) != len(self.frequencies_hz)):
            raise ValueError("damping needs one ratio per entry of frequencies_hz")
        return self

    def bind(self, rig, rate):
        data = self.model_dump(exclude={"from_model", "modes", "frequency_error"})
        if self.from_model:
            hz, zeta = _model_modes(rig, self.link, self.modes)
            data.update(frequencies_hz=hz.tolist(), damping=zeta.tolist())
        data["frequencies_hz"] = [(1.0 + self.frequency_error) * f for f in data["frequencies_hz"]]
        data["sample_rate"] = self.sample_rate or rate
        bound = ShapedStep.model_validate(data)
        bound.impulses  # noqa: B018  (designed now, so a bad design fails at bind)
        return bound

    @cached_property
    def impulses(self) -> shaping.Shaper:
        self._unbound()
        f = [(1.0 + self.frequency_error) * f for f in self.frequencies_hz]
        shaper = shaping.multi_mode(self.shaper, f, self.damping or [0.0] * len(f))
        return shaper.rounded(1.0 / self.sample_rate) if self.sample_rate else shaper

    def _evaluate(self, t):
        imp = self.impulses
        reached = (t[..., None] - self.t0 - imp.times) >= -_TIME_TOLERANCE
        return self.amplitude * np.sum(np.where(reached, imp.amplitudes, 0.0), axis=-1)

    @cached_property
    def _levels(self) -> tuple[list[float], list[float]]:
        """(impulse times, the value with the first n of them reached, n = 0 .. N, summed as
        ``_evaluate`` sums them)."""
        imp = self.impulses
        first = np.arange(len(imp.times))
        levels = [float(self.amplitude * np.sum(np.where(first < n, imp.amplitudes, 0.0), axis=-1))
                  for n in range(len(first) + 1)]
        return imp.times.tolist(), levels

    def _scalar(self, t):
        times, levels = self._levels
        x, low, high = t - self.t0, 0, len(times)
        while low < high:  # the impulses reached form a prefix (the times ascend): count them
            mid = (low + high) // 2
            if x - times[mid] >= -_TIME_TOLERANCE:
                low = mid + 1
            else:
                high = mid
        return levels[low]


class LowpassStep(_FromModel):
    """The step through an n-th order Butterworth low-pass discretised at ``sample_rate``
    (Mohamed 2005 section 3.2.2), held between samples. Cut-off ``cutoff_hz``, or from the model:
    ``cutoff_ratio`` times its first mode (Mohamed 2005 section 4.2: 50 %)."""

    kind: Literal["lowpass_step"]
    order: Annotated[int, Field(ge=1, le=10)] = 3
    cutoff_hz: Positive | None = None
    cutoff_ratio: Positive = 0.5

    @model_validator(mode="after")
    def _design(self):
        if self.from_model == (self.cutoff_hz is not None):
            raise ValueError("give cutoff_hz or from_model = true (one of them)")
        return self

    def bind(self, rig, rate):
        data = self.model_dump(exclude={"from_model", "frequency_error", "cutoff_ratio"})
        if self.from_model:
            hz, _ = _model_modes(rig, self.link, 1)
            data["cutoff_hz"] = self.cutoff_ratio * float(hz[0])
        data["cutoff_hz"] *= 1.0 + self.frequency_error
        data["sample_rate"] = self.sample_rate or rate
        bound = LowpassStep.model_validate(data)
        try:
            bound.response  # noqa: B018  (designed now, so a bad design fails at bind)
        except ValueError as exc:
            raise ValueError(f"cutoff_hz: {exc}") from None
        return bound

    @cached_property
    def response(self):
        """Unit-step response of the discrete filter by sample index."""
        self._unbound()
        if self.sample_rate is None:
            raise ValueError("a lowpass_step is discrete: it needs sample_rate (or a controller to bind it)")
        cutoff = (1.0 + self.frequency_error) * self.cutoff_hz
        return shaping.StepResponse(shaping.butterworth(self.order, cutoff, self.sample_rate))

    def _evaluate(self, t):
        response = self.response
        k = np.floor((t - self.t0) * self.sample_rate + 1e-6)
        return np.where(k >= 0, self.amplitude * response(np.maximum(k, 0).astype(int)), 0.0)

    def _scalar(self, t):
        response = self.response
        k = math.floor((t - self.t0) * self.sample_rate + 1e-6)
        return self.amplitude * response.at(k) if k >= 0 else 0.0


Signal = Annotated[
    Union[Constant, Step, Ramp, Sine, SumOfSines, Chirp, PointToPoint, ShapedStep, LowpassStep],
    Field(discriminator="kind"),
]

_SIGNAL = TypeAdapter(Signal)


def bound(signal: Signal, rig, rate: float, key: str) -> Signal:
    """``signal.bind(rig, rate)`` for the controller key ``key`` (``reference``): a design that
    does not fit the rig is an error naming the key."""
    try:
        return signal.bind(rig, rate)
    except ValueError as exc:
        raise InstrumentError(key, str(exc)) from None


def parse_signal(data: dict) -> Signal:
    """Validate a mapping such as ``{"kind": "step", "amplitude": 2}`` into its signal model."""
    return _SIGNAL.validate_python(data)

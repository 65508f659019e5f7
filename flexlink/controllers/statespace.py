"""``statespace``: a discrete linear controller x[k+1] = A x[k] + B y[k], u[k] = C x[k] + D y[k]
at its rate. The matrices come from one of

* an ``.npz`` file (``file``: keys A, B, C, D and dt, the sample period the matrices are for,
  as ``save`` writes them, e.g. for ``flexlink synthesize`` and ``flexlink identify``),
* inline ``A``, ``B``, ``C``, ``D``,
* a **design function** (``design``: its name in ``flexlink.registry.DESIGNS``, where
  packages add theirs through the entry-point group ``flexlink.designs`` or ``register``; a
  scenario names a design, it never names code). It is called at build time as
  ``design(plant, rate, inputs, outputs, **parameters)`` with the ``Plant`` (the rig and its
  bound instruments, e.g. for ``flexlink.lti.linearize`` between ``outputs`` and ``inputs``),
  the rate [Hz], the controller's input slots and output actuators, and the scenario's
  ``parameters`` table; it returns (A, B, C, D) at that rate or a ``control.StateSpace``: a
  continuous one is discretised with a zero-order hold at the rate (``flexlink.lti.discretize``,
  as the loop holds the commands), a discrete one must be at the rate. Built in: the hub-angle paper's
  robust designs ``hinf``, ``lsdp`` and ``mu`` (``flexlink.synthesis``) and the tube paper's
  ``arx_lqg`` (``flexlink.identification``).

The inputs y are the listed bus slots, the outputs u the commands (u = K y: any feedback sign
is in K). ``output_limit`` saturates each command."""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Annotated, Any, Literal

import control
import numpy as np
from pydantic import Field, model_validator

from flexlink import lti
from flexlink.controllers.base import Controller, ControllerConfig
from flexlink.registry import DESIGNS

Matrix = list[list[float]]


def save(K: control.StateSpace, path) -> None:
    """A discrete controller as the ``file`` source reads it: A, B, C, D and dt in an .npz."""
    with open(path, "wb") as f:  # a file object: np.savez would add .npz to a temporary's name
        np.savez(f, A=np.asarray(K.A), B=np.asarray(K.B), C=np.asarray(K.C), D=np.asarray(K.D), dt=np.array(K.dt))


class StateSpaceConfig(ControllerConfig):
    kind: Literal["statespace"] = "statespace"
    file: str | None = None  # .npz, relative to the scenario file
    A: Matrix | None = None
    B: Matrix | None = None
    C: Matrix | None = None
    D: Matrix | None = None
    design: str | None = None  # a registered design function (module docstring)
    parameters: dict[str, Any] = {}  # keyword arguments of the design function
    output_limit: Annotated[float, Field(gt=0)] | None = None

    @model_validator(mode="after")
    def _one_source(self):
        inline = [m is not None for m in (self.A, self.B, self.C, self.D)]
        sources = (self.file is not None) + all(inline) + (self.design is not None)
        if sources != 1 or (any(inline) and not all(inline)):
            raise ValueError("give one of file, design, or all of A, B, C, D")
        if self.parameters and self.design is None:
            raise ValueError("parameters are the design function's: give design")
        return self


class StateSpace(Controller):
    Config = StateSpaceConfig

    def __init__(self, name, config):
        self.A = self.B = self.C = self.D = None
        super().__init__(name, config)

    def design(self, plant):
        c = self.config
        if c.file is not None:
            source, (A, B, C, D) = "file", self._read(Path(plant.rig.scenario.source).parent)
        elif c.design is not None:
            source, (A, B, C, D) = f"design: {c.design}", self._designed(plant)
        else:
            source, (A, B, C, D) = "", (np.atleast_2d(np.asarray(m, dtype=float)) for m in (c.A, c.B, c.C, c.D))
        where = f"{source}: " if source else ""
        n = A.shape[0]
        if A.ndim != 2 or A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or D.shape != (C.shape[0], B.shape[1]):
            raise ValueError(f"{where}matrices do not fit: A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape}")
        if B.shape[1] != len(self.inputs) or C.shape[0] != len(c.outputs):
            raise ValueError(f"{where}a {C.shape[0]}x{B.shape[1]} controller for {len(c.outputs)} outputs and "
                             f"{len(self.inputs)} inputs")
        self.A, self.B, self.C, self.D = A, B, C, D
        self.reset()

    def _read(self, folder: Path) -> tuple[np.ndarray, ...]:
        c = self.config
        path = Path(c.file)
        if not path.is_absolute():
            path = folder / path
        try:
            with np.load(path) as f:
                A, B, C, D, dt = (np.atleast_2d(f[k]) if k != "dt" else float(f[k]) for k in ("A", "B", "C", "D", "dt"))
        except (OSError, KeyError, ValueError) as exc:
            raise ValueError(f"file: cannot read {path}: {exc}") from None
        if abs(dt * c.rate - 1.0) > 1e-9:
            raise ValueError(f"file: {path} holds a controller for dt = {dt:g} s, not 1 / rate = {1 / c.rate:g} s")
        return A, B, C, D

    def _designed(self, plant) -> tuple[np.ndarray, ...]:
        """(A, B, C, D) at the rate from the design function (module docstring)."""
        c = self.config
        try:
            function = DESIGNS.get(c.design)
        except KeyError as exc:
            raise ValueError(f"design: {exc.args[0]}") from None
        except (ImportError, AttributeError) as exc:  # a package's entry point that does not load
            raise ValueError(f"design: cannot load the designs' entry points: {exc}") from None
        args = (plant, c.rate, list(self.inputs), list(c.outputs))
        try:
            inspect.signature(function).bind(*args, **c.parameters)
        except TypeError as exc:
            raise ValueError(f"parameters: {c.design} does not take them: {exc}") from None
        out = function(*args, **c.parameters)
        if isinstance(out, control.StateSpace):
            if out.isctime(strict=True):
                out = lti.discretize(out, c.rate)
            elif out.dt is not True and abs(out.dt * c.rate - 1.0) > 1e-9:
                raise ValueError(f"design: {c.design} returned a controller for dt = {out.dt:g} s, "
                                 f"not 1 / rate = {1 / c.rate:g} s")
            out = (out.A, out.B, out.C, out.D)
        if not (isinstance(out, (tuple, list)) and len(out) == 4):
            raise ValueError(f"design: {c.design} returned {type(out).__name__}, not (A, B, C, D) or a control.StateSpace")
        try:
            return tuple(np.atleast_2d(np.asarray(m, dtype=float)) for m in out)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"design: {c.design} returned matrices that are not arrays of numbers: {exc}") from None

    def reset(self):
        self.x = None if self.A is None else np.zeros(self.A.shape[0])

    def step(self, t, inputs):
        u = self.C @ self.x + self.D @ inputs
        self.x = self.A @ self.x + self.B @ inputs
        limit = self.config.output_limit
        return u if limit is None else np.clip(u, -limit, limit)

"""``statespace``: a discrete linear controller x[k+1] = A x[k] + B y[k], u[k] = C x[k] + D y[k]
at its rate, the matrices from an ``.npz`` file (keys A, B, C, D and dt, the sample period the
matrices are for, e.g. written by ``flexlink synthesize``) or given inline. The inputs y are
the listed bus slots, the outputs u the commands (u = K y: any feedback sign is in K).
``output_limit`` saturates each command."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from flexlink.controllers.base import Controller, ControllerConfig

Matrix = list[list[float]]


class StateSpaceConfig(ControllerConfig):
    kind: Literal["statespace"] = "statespace"
    file: str | None = None  # .npz, relative to the scenario file
    A: Matrix | None = None
    B: Matrix | None = None
    C: Matrix | None = None
    D: Matrix | None = None
    output_limit: Annotated[float, Field(gt=0)] | None = None

    @model_validator(mode="after")
    def _one_source(self):
        inline = [m is not None for m in (self.A, self.B, self.C, self.D)]
        if not ((self.file is None and all(inline)) or (self.file is not None and not any(inline))):
            raise ValueError("give either file or all of A, B, C, D")
        return self


class StateSpace(Controller):
    Config = StateSpaceConfig

    def __init__(self, name, config):
        self.A = self.B = self.C = self.D = None
        super().__init__(name, config)

    def bind(self, rig):
        c = self.config
        if c.file is not None:
            path = Path(c.file)
            if not path.is_absolute():
                path = Path(rig.scenario.source).parent / path
            try:
                with np.load(path) as f:
                    A, B, C, D, dt = (np.atleast_2d(f[k]) if k != "dt" else float(f[k]) for k in ("A", "B", "C", "D", "dt"))
            except (OSError, KeyError, ValueError) as exc:
                raise ValueError(f"file: cannot read {path}: {exc}") from None
            if abs(dt * c.rate - 1.0) > 1e-9:
                raise ValueError(f"file: {path} holds a controller for dt = {dt:g} s, not 1 / rate = {1 / c.rate:g} s")
        else:
            A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (c.A, c.B, c.C, c.D))
        n = A.shape[0]
        if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or D.shape != (C.shape[0], B.shape[1]):
            raise ValueError(f"matrices do not fit: A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape}")
        if B.shape[1] != len(self.inputs) or C.shape[0] != len(c.outputs):
            raise ValueError(f"a {C.shape[0]}x{B.shape[1]} controller for {len(c.outputs)} outputs and "
                             f"{len(self.inputs)} inputs")
        self.A, self.B, self.C, self.D = A, B, C, D
        self.reset()

    def reset(self):
        self.x = None if self.A is None else np.zeros(self.A.shape[0])

    def step(self, t, inputs):
        u = self.C @ self.x + self.D @ inputs
        self.x = self.A @ self.x + self.B @ inputs
        limit = self.config.output_limit
        return u if limit is None else np.clip(u, -limit, limit)

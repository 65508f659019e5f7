"""Layer 6: the controllers and the actuators at a sample instant, on the signal bus.

A controller's law (``Controller.law``) is stepped at its instants and its outputs are written
back to its bus slots, ``delay`` samples late with a computation delay, zeros outside its
active window (``active``). Each actuator's command is the sum of the held contributions of the
controllers driving it (zeroed and added anew at every instant), plus any external command
(``Experiment.inject``), then passes the actuator's own limits and dynamics (its writer).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from flexlink.bus import Layout


def runner(ctrl, bus: np.ndarray, floats: memoryview, slots: range, inputs: np.ndarray) -> Callable[[float], None]:
    """``ctrl`` stepped at the sample instant t on the bus (its ``law`` reading the slots
    ``inputs``): its outputs written back to ``slots``, one sample late with a computation
    delay, zeros outside its active window; ``floats`` is the bus's memoryview."""
    window = ctrl.config.active
    # one output is a float, written as one (faster than numpy's item assignment)
    out, outputs = (floats, slots.start) if len(slots) == 1 else (bus, slice(slots.start, slots.stop))
    law = ctrl.law(bus, inputs)
    compute = delayed(law, ctrl.config.delay) if ctrl.config.delay else law

    if window is None and not ctrl.config.delay:
        return lambda t: out.__setitem__(outputs, law(t))

    def run(t: float) -> None:
        if window is not None and not window[0] <= t < window[1]:
            out[outputs] = 0.0
            return
        y = compute(t)
        if y is not None:
            out[outputs] = y

    return run


def delayed(law: Callable, samples: int) -> Callable:
    """``law`` with a computation delay of ``samples`` samples: each call returns the outputs
    of the call that many before (None before the first is due)."""
    held = deque([None] * samples)

    def late(t):
        held.append(law(t))
        return held.popleft()

    return late


class Commands:
    """The actuators' summed commands of one run, written into the bus after the slots and
    applied through the actuators' writers (to ``data``'s controls and applied forces)."""

    def __init__(self, layout: Layout, actuators: dict, bus: np.ndarray, floats: memoryview, data):
        self.floats, self.data = floats, data
        self.external = [0.0] * len(actuators)  # the held external contributions
        self.qfrc = np.zeros(data.qfrc_applied.shape)
        self.adds_qfrc = any(act.adds_qfrc for act in actuators.values())
        self.writers = [(layout.command(i), layout.drivers[i], act.writer(data, self.qfrc))
                        for i, act in enumerate(actuators.values())]

    def apply(self) -> None:
        """Each actuator's command: its drivers' contributions and then the external one,
        added, into the bus after the slots, and applied."""
        bus = self.floats
        if self.adds_qfrc:
            self.qfrc[:] = 0.0
        for (slot, drivers, write), extra in zip(self.writers, self.external):
            command = 0.0
            for s in drivers:
                command += bus[s]
            command += extra
            bus[slot] = command
            write(command)
        if self.adds_qfrc:
            self.data.qfrc_applied[:] = self.qfrc

"""The instruments' batched readout at a sample instant: each clock's sensors as steps that
write their bus slots.

The linear link sensors of a link (``linear_readout``: a gain times a row of qpos) are read
together as one matrix product, through their electrical chains too where those are affine
(``RealisedChain.affine``); the other sensors are read one by one through their chains
(``RealisedChain.path``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from functools import partial

import mujoco
import numpy as np

from flexlink.instruments import electrical


def reads(sensors: list, sensor_slots: dict, bus: np.ndarray, data: mujoco.MjData,
          streams: dict) -> tuple[list, list]:
    """The sensors of one clock as (products, reads): the linear link sensors
    (``linear_readout``) of each link as one matrix product into their bus slots, through
    their chains too where those are affine (``RealisedChain.affine``), and then (bus or its
    floats, slot, sample()) for the other chains after a product that are not neutral and for
    every other sensor. A one-channel sensor's slot is a number, so its value and its chain are
    floats. ``streams`` holds the run's noise streams of the products, by their sensors."""
    groups: dict[tuple, list] = {}
    single = []
    floats = memoryview(bus)  # a one-channel slot is read and written as a float, faster than numpy's

    def at(slot: int | slice):
        return floats if isinstance(slot, int) else bus

    for sensor in sensors:
        linear = sensor.linear_readout()
        slot = _index(sensor_slots[sensor.name])
        if linear is None:
            single.append((at(slot), slot, _then(sensor.reader(data), sensor.chain.path(len(sensor.channels)))))
        else:
            groups.setdefault(tuple(linear[2]), []).append((slot, sensor, linear))
    products = []
    for adr, members in groups.items():
        spans = [sensor_slots[sensor.name] for _, sensor, _ in members]
        slots = np.concatenate([np.arange(span.start, span.stop) for span in spans])
        W = np.vstack([gain[:, None] * W for _, _, (gain, W, _) in members])
        affine = [sensor.chain.affine() for _, sensor, _ in members]
        through = [(sensor.chain if a is not None else None, len(sensor.channels))
                   for a, (_, sensor, _) in zip(affine, members)]  # the chains the product takes
        gain = np.concatenate([np.full(n, a[0] if a else 1.0) for a, (_, n) in zip(affine, through)])
        offset = np.concatenate([np.full(n, a[1] if a else 0.0) for a, (_, n) in zip(affine, through)])
        noise = None
        if any(chain is not None and chain.config.noise_std > 0 for chain, _ in through):
            # one stream for these sensors, in every phase of their clock
            key = tuple(sensor.name for _, sensor, _ in members)
            noise = streams.setdefault(key, electrical.noise_rows(through))
        products += _product(W, data.qpos, _contiguous(np.array(adr)), bus, _contiguous(slots), gain, offset, noise)
        single += [(at(slot), slot, _then(partial(at(slot).__getitem__, slot), sensor.chain.path(len(sensor.channels))))
                   for a, (slot, sensor, _) in zip(affine, members) if a is None and not sensor.chain.neutral]
    return products, single


def _product(W: np.ndarray, qpos: np.ndarray, adr: np.ndarray | slice, bus: np.ndarray, index: np.ndarray | slice,
             gain: np.ndarray, offset: np.ndarray, noise: Iterator[list] | None) -> list[Callable[[], None]]:
    """bus[index] = gain (W qpos[adr]) + offset + noise, element by element as the chains
    compute it, as steps in place on views made once (where the indices are in a row)."""
    y = bus[index] if isinstance(index, slice) else np.empty(len(W))
    add = np.add
    if isinstance(adr, slice):
        dot, q = W.dot, qpos[adr]
        if noise is not None and isinstance(index, slice) and np.all(gain == 1.0) and np.all(offset == 0.0):
            # the common case in one step; the noise added as floats, which costs less than a
            # numpy call for the few channels of a link
            draw, floats, span = noise.__next__, memoryview(bus), range(index.start, index.stop)

            def product() -> None:
                dot(q, y)
                for i, n in zip(span, draw()):
                    floats[i] += n

            return [product]
        steps = [partial(dot, q, y)]
    else:
        steps = [lambda: W.dot(qpos[adr], y)]
    if np.any(gain != 1.0):
        steps.append(partial(np.multiply, y, gain, y))
    if np.any(offset != 0.0):
        steps.append(partial(add, y, offset, y))
    if noise is not None:
        draw = noise.__next__
        steps.append(lambda: add(y, draw(), y))
    if not isinstance(index, slice):
        steps.append(lambda: bus.__setitem__(index, y))
    return steps


def _index(slots: slice) -> int | slice:
    """A sensor's bus slots: a number for one channel."""
    return slots.start if slots.stop - slots.start == 1 else slots


def _contiguous(index: np.ndarray) -> np.ndarray | slice:
    """Indices in a row as a slice (a view, not a copy)."""
    if len(index) and np.all(np.diff(index) == 1):
        return slice(int(index[0]), int(index[-1]) + 1)
    return index


def _then(measure: Callable[[], object], chain: Callable | None) -> Callable[[], object]:
    """A sample: the measurement through the chain (None: a neutral one)."""
    return measure if chain is None else lambda: chain(measure())

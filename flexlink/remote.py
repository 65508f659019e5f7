"""Front end: a controller outside the process (``flexlink serve``) over TCP, and its Python
client. The wire protocol is ``docs/protocol.md``: length-prefixed frames, a header naming the
channels and actuators once, then one observation and one command per served instant as
little-endian float64 arrays.

The scenario controllers the client stands in for are swapped, before the rig is built, for
``remote`` stand-ins (``flexlink.controllers.remote``) at the served clock that sample the same
inputs (``stand_ins``); with nothing replaced, one stand-in named ``client`` drives every
actuator. At each served instant the experiment (``start`` / ``advance`` / ``observe`` /
``result``) reaches the stand-ins, whose output is the round trip: the observation (time, every
sensor channel, the bus ports asked for) goes out, the client's command comes back and is
published, added to the remaining controllers' commands on the same actuators, applied and
logged as an in-process controller's would be. So in lockstep (simulated time waits for the
client) a client running a controller's law reproduces ``flexlink run`` bit for bit, and a
client sending zeros with nothing replaced reproduces the scenario's run. ``realtime`` paces the
served instants to the wall clock: a command that has not come by the next instant is a missed
deadline, and the last command is held.

A client that breaks the protocol (a malformed frame, a wrong count of values, NaN, a value
outside an actuator's command range), stays silent past the timeout or disconnects ends the run
(``ClientError``): it gets an error frame, and the series up to that instant are the result.
One client at a time: a second gets an error frame and is closed.
"""

from __future__ import annotations

import math
import socket
import struct
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from flexlink.controllers.remote import Remote, RemoteConfig
from flexlink.divergence import DivergenceError
from flexlink.errors import ScenarioError, keyed
from flexlink.registry import CONTROLLERS
from flexlink.scenario import Scenario

# the stand-in kind exists while a server can set its source: not an entry point, so a scenario
# file that names it gets the usual "unknown controller kind" line
CONTROLLERS.register("remote")(Remote)

VERSION = 1
HELLO, OBSERVATION, COMMAND, END, ERROR = b"H", b"O", b"C", b"E", b"X"
MAX_FRAME = 1 << 20  # bytes after the length; a longer length is a malformed frame
CLIENT = "client"  # the stand-in's name when no controller is replaced
_LENGTH = struct.Struct("<I")
_HELLO = struct.Struct("<IIIddd")  # version, observed values, commanded actuators, rate, dt, duration


class ClientError(Exception):
    """The client broke the protocol, fell silent or disconnected; one line."""


class RemoteError(Exception):
    """The server's error frame, as the Python client raises it."""


# ---- the scenario with its stand-ins ------------------------------------------------------
def served_rate(scenario: Scenario, replace: Sequence[str], clock: str | None) -> float:
    """The served clock [Hz]: ``clock`` (a controller's name or a rate in Hz), by default the
    rate of the replaced controllers (they must agree), else ``simulation.record_rate``."""
    source, controllers = scenario.source, scenario.controllers
    if clock is None:
        rates = {controllers[name].rate for name in replace if name in controllers}
        if len(rates) > 1:
            raise keyed(source, "replace", f"the replaced controllers run at {', '.join(f'{r:g}' for r in sorted(rates))} Hz: "
                                             "give the served clock with --clock")
        return rates.pop() if rates else scenario.simulation.record_rate
    if clock in controllers:
        return controllers[clock].rate
    try:
        rate = float(clock)
    except ValueError:
        rate = math.nan
    if not (math.isfinite(rate) and rate > 0):
        raise keyed(source, f"clock {clock}", f"a controller ({', '.join(controllers) or 'none'}) or a rate in Hz > 0")
    return rate


def stand_ins(scenario: Scenario, replace: Sequence[str], rate: float) -> Scenario:
    """``scenario`` with each controller of ``replace`` a ``remote`` stand-in at ``rate`` with
    its inputs, outputs and reference; with none replaced, a stand-in ``client`` on every actuator."""
    controllers, source = dict(scenario.controllers), scenario.source
    for name in replace:
        old = controllers.get(name)
        if old is None or old.kind == "remote":
            raise keyed(source, f"replace {name}", f"no controller {name!r} (controllers: {', '.join(scenario.controllers) or 'none'})")
        inputs = list(old.inputs.values()) if isinstance(old.inputs, dict) else list(old.inputs)
        controllers[name] = RemoteConfig(rate=rate, inputs=inputs, outputs=list(old.outputs),
                                         reference=getattr(old, "reference", None))
    if not replace:
        if CLIENT in controllers:
            raise keyed(source, f"controllers.{CLIENT}", "is the name of the client's stand-in: give --replace")
        controllers[CLIENT] = RemoteConfig(rate=rate, outputs=list(scenario.actuators))
    return scenario.model_copy(update={"controllers": controllers})


def experiment(scenario: Scenario, replace: Sequence[str], clock: str | None):
    """The ``Experiment`` of ``scenario`` with its stand-ins (``stand_ins``) and their names; a
    served clock that is not a whole number of physics steps is an error naming ``--clock``."""
    from flexlink.loop import Experiment

    rate = served_rate(scenario, replace, clock)
    names = list(replace) or [CLIENT]
    try:
        return Experiment(stand_ins(scenario, replace, rate)), names
    except ScenarioError as exc:
        for name in names:
            prefix = f"{scenario.source}: controllers.{name}.rate: "
            if str(exc).startswith(prefix) and clock is not None:
                raise keyed(scenario.source, f"clock {clock}", str(exc)[len(prefix):]) from None
        raise


# ---- frames -------------------------------------------------------------------------------
def frame(kind: bytes, payload: bytes = b"") -> bytes:
    """A frame: u32 length of what follows, the type byte, the payload."""
    return _LENGTH.pack(len(payload) + 1) + kind + payload


class _Frames:
    """Frames read from a socket, each by a deadline (``time.monotonic``)."""

    def __init__(self, sock: socket.socket, peer: str = "the client"):
        self.sock, self.peer, self.buffer = sock, peer, bytearray()

    def read(self, deadline: float) -> tuple[bytes, bytes] | None:
        """The next (type, payload), or None at the deadline; a closed connection or a length
        beyond ``MAX_FRAME`` is a ``ClientError`` naming the ``peer``. Past the deadline, what
        has already arrived is still read once."""
        polled = False
        while True:
            if len(self.buffer) >= 4:
                (n,) = _LENGTH.unpack_from(self.buffer)
                if not 1 <= n <= MAX_FRAME:
                    raise ClientError(f"malformed frame: length {n} (1 to {MAX_FRAME} bytes)")
                if len(self.buffer) >= 4 + n:
                    kind, payload = bytes(self.buffer[4:5]), bytes(self.buffer[5:4 + n])
                    del self.buffer[:4 + n]
                    return kind, payload
            left = max(deadline - time.monotonic(), 0.0)
            if left == 0.0 and polled:
                return None
            polled = left == 0.0
            self.sock.settimeout(left)  # 0: a look without waiting
            try:
                chunk = self.sock.recv(65536)
            except (TimeoutError, BlockingIOError):
                return None
            except OSError as exc:
                raise ClientError(f"the connection failed: {exc.strerror or exc}") from None
            if not chunk:
                raise ClientError(f"{self.peer} disconnected")
            self.buffer += chunk


def _names(blob: bytes, n: int) -> list[str]:
    names = blob.split(b"\0")
    if len(names) != n + 1 or names[-1]:
        raise RemoteError(f"malformed header: expected {n} NUL-terminated names")
    return [name.decode() for name in names[:-1]]


# ---- the server -----------------------------------------------------------------------------
@dataclass
class Outcome:
    """How a served run went: ``complete`` unless the client ended it (``message``);
    ``instants`` served in ``run_s`` wall seconds, ``missed`` deadlines (realtime); per
    instant, ``wait_s`` from sending the observation to the command, ``lateness_s`` of the
    observation against the wall clock (realtime)."""

    complete: bool = True
    message: str = ""
    instants: int = 0
    missed: int = 0
    run_s: float = 0.0
    wait_s: list[float] = field(default_factory=list)
    lateness_s: list[float] = field(default_factory=list)


class Server:
    """Serves one run of ``exp`` (built by ``experiment``, stand-ins ``standing``) to one client
    on ``host``:``port`` (0: the OS picks; ``port`` tells which). ``observe`` names extra bus
    ports (``<controller>.<port>``); ``timeout`` [s] bounds the wait for a client's command in
    lockstep."""

    def __init__(self, exp, standing: Sequence[str], *, observe: Sequence[str] = (), host: str = "127.0.0.1",
                 port: int = 0, realtime: bool = False, timeout: float = 30.0):
        source = exp.scenario.source
        self.exp, self.realtime, self.timeout = exp, realtime, timeout
        stand = [exp.controllers[name] for name in standing]
        self.rate = stand[0].config.rate
        self.actuators = list(dict.fromkeys(a for c in stand for a in c.config.outputs))
        for port_name in observe:
            if port_name not in exp.slots or port_name in exp.channels:
                raise keyed(source, f"observe {port_name}", "not a controller's bus port (<controller>.<port>)")
        self.names = list(exp.channels) + list(observe)
        self.keys = [exp.slot_keys[exp.slots[name]] for name in self.names]
        self.ranges = [tuple(map(float, exp.actuators[a].command_range())) for a in self.actuators]
        self._observation = struct.Struct(f"<Qd{len(self.names)}d")
        self._command = struct.Struct(f"<Q{len(self.actuators)}d")
        for ctrl in stand:  # each actuator's command goes to its first stand-in, 0 from the others
            first = [self.actuators.index(a) if self._owner(stand, a) is ctrl else None for a in ctrl.config.outputs]
            ctrl.source = self._source(first)
        self.listener = socket.create_server((host, port))
        self.host, self.port = self.listener.getsockname()[:2]

    @staticmethod
    def _owner(stand, actuator):
        return next(c for c in stand if actuator in c.config.outputs)

    def _source(self, picks: list[int | None]):
        """The stand-in's law: its share of the client's command at t (one round trip per instant)."""
        if len(picks) == 1:
            (i,) = picks
            return (lambda t: self._at(t)[i]) if i is not None else (lambda t: 0.0)
        return lambda t: [0.0 if i is None else self._at(t)[i] for i in picks]

    def _header(self, duration: float) -> bytes:
        """The header frame's payload (docs/protocol.md)."""
        exp = self.exp
        head = _HELLO.pack(VERSION, len(self.names), len(self.actuators), self.rate, exp.dt, duration)
        ranges = struct.pack(f"<{2 * len(self.ranges)}d", *[v for r in self.ranges for v in r])
        names = b"".join(name.encode() + b"\0" for name in self.names + self.actuators)
        return head + ranges + names

    def serve(self, duration: float, seed: int | None = None, *, accept_timeout: float | None = None,
              on_sample=None, on_series=None) -> Outcome:
        """Wait for a client (up to ``accept_timeout`` s), send the header, run the experiment
        for ``duration`` [s] with it and say how it went (``exp.result()`` holds the series)."""
        self.listener.settimeout(accept_timeout)
        try:
            self.client, _ = self.listener.accept()
        except TimeoutError:
            raise ClientError(f"no client connected within {accept_timeout:g} s") from None
        self.client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.outcome = outcome = Outcome()
        self._frames, self._t, self._last = _Frames(self.client), None, [0.0] * len(self.actuators)
        stop = threading.Event()
        refuser = threading.Thread(target=self._refuse, args=(stop,), daemon=True)
        refuser.start()
        began = time.monotonic()
        try:
            self._send(HELLO, self._header(duration))
            self._wall0 = None
            self.exp.start(seed, on_sample=on_sample, on_series=on_series)
            self.exp.advance(until=duration)
            self.exp.flush()
            self._send(END, f"done: {outcome.instants} instants, {outcome.missed} missed deadlines".encode())
        except ClientError as exc:
            outcome.complete = False
            outcome.message = f"{exc} (at t = {self.exp.time:.6g} s, instant {max(outcome.instants - 1, 0)})"
            self.exp.flush()
            self._send(ERROR, outcome.message.encode())
        except DivergenceError as exc:
            self._send(ERROR, str(exc).encode())
            raise
        finally:
            outcome.run_s = time.monotonic() - began
            stop.set()
            refuser.join(timeout=5.0)
            self.client.close()
            self.listener.close()
        return outcome

    def _send(self, kind: bytes, payload: bytes) -> None:
        try:
            self.client.sendall(frame(kind, payload))
        except OSError:  # a client gone before the run's end: it ends the run
            if kind in (HELLO, OBSERVATION):
                raise ClientError("the client disconnected") from None

    def _refuse(self, stop: threading.Event) -> None:
        """A second client gets an error frame and is closed, while the first is served."""
        self.listener.settimeout(0.1)
        while not stop.is_set():
            try:
                other, _ = self.listener.accept()
            except (TimeoutError, OSError):
                continue
            with other:
                other.sendall(frame(ERROR, f"busy: serving another client on port {self.port} (one at a time)".encode()))

    def _at(self, t: float) -> list[float]:
        """The client's command at the served instant t (one round trip per instant)."""
        if t != self._t:
            self._t = t
            self._last = self._exchange(t)
        return self._last

    def _exchange(self, t: float) -> list[float]:
        outcome, k = self.outcome, self.outcome.instants
        now = time.monotonic()
        if self.realtime:
            if self._wall0 is None:
                self._wall0 = now - t
            due = self._wall0 + t
            if now < due:
                time.sleep(due - now)
                now = time.monotonic()
            outcome.lateness_s.append(now - due)
            deadline = due + 1.0 / self.rate
        else:
            deadline = now + self.timeout
        observed = self.exp.observe()
        self._send(OBSERVATION, self._observation.pack(k, t, *[observed[key] for key in self.keys]))
        outcome.instants = k + 1
        command = self._receive(k, deadline)
        outcome.wait_s.append(time.monotonic() - now)
        if command is None:
            if not self.realtime:
                raise ClientError(f"no command within {self.timeout:g} s")
            outcome.missed += 1
            return self._last
        return command

    def _receive(self, k: int, deadline: float) -> list[float] | None:
        """The command for instant k (earlier ones, late, are dropped), or None at the deadline."""
        while True:
            got = self._frames.read(deadline)
            if got is None:
                return None
            kind, payload = got
            if kind != COMMAND:
                raise ClientError(f"malformed frame: type {kind.decode('latin-1')!r}, expected a command 'C'")
            n = len(self.actuators)
            if len(payload) != self._command.size:
                values = (len(payload) - 8) / 8
                raise ClientError(f"a command carries the instant and {n} values ({', '.join(self.actuators)}), "
                                  f"got {values:g} values ({len(payload)} bytes)")
            instant, *values = self._command.unpack(payload)
            if instant < k and self.realtime:
                continue
            if instant != k:
                raise ClientError(f"a command for instant {instant}, expected {k}")
            for name, value, (low, high) in zip(self.actuators, values, self.ranges):
                if not math.isfinite(value):
                    raise ClientError(f"command {name}: {value} is not a finite number")
                if not low <= value <= high:
                    raise ClientError(f"command {name}: {value:g} is outside the actuator's range [{low:g}, {high:g}]")
            return values


def summary(server: Server, outcome: Outcome, duration: float) -> dict:
    """The ``serve`` block of the metrics JSON: the run's state and the timing of its instants
    (median and 99th percentile [s]; lateness only when paced to the wall clock)."""
    def spread(values):
        if not values:
            return None
        v = np.asarray(values)
        return {"median": float(np.median(v)), "p99": float(np.quantile(v, 0.99)), "max": float(v.max())}

    return {"complete": outcome.complete, "ended": outcome.message or "done", "duration": duration,
            "clock_hz": server.rate, "realtime": server.realtime, "commanded": server.actuators,
            "observed": server.names, "instants": outcome.instants, "run_s": outcome.run_s,
            "missed_deadlines": outcome.missed,
            "wait_s": spread(outcome.wait_s), "lateness_s": spread(outcome.lateness_s)}


# ---- the Python client ----------------------------------------------------------------------
class Client:
    """A controller in Python outside the server's process. ``channels``: the observed names
    (``time`` comes too), ``actuators`` with their command ``ranges``, the served ``rate``
    [Hz], the physics ``dt`` and the run's ``duration`` [s], from the header."""

    def __init__(self, host: str, port: int, timeout: float = 30.0):
        self.timeout = timeout
        self.sock = socket.create_connection((host, port), timeout=timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._frames = _Frames(self.sock, "the server")
        payload = self._expect(HELLO)
        version, n_obs, n_cmd, self.rate, self.dt, self.duration = _HELLO.unpack_from(payload)
        if version != VERSION:
            raise RemoteError(f"protocol version {version}, this client speaks {VERSION}")
        at = _HELLO.size + 16 * n_cmd
        bounds = struct.unpack_from(f"<{2 * n_cmd}d", payload, _HELLO.size)
        names = _names(payload[at:], n_obs + n_cmd)
        self.channels, self.actuators = names[:n_obs], names[n_obs:]
        self.ranges = dict(zip(self.actuators, zip(bounds[::2], bounds[1::2])))
        self._observation = struct.Struct(f"<Qd{n_obs}d")
        self._command = struct.Struct(f"<Q{n_cmd}d")
        self._k: int | None = None
        self._last: dict[str, float] = {}

    def _expect(self, kind: bytes) -> bytes | None:
        """The payload of the next frame of ``kind`` (None for the end frame); an error frame raises."""
        try:
            got = self._frames.read(time.monotonic() + self.timeout)
        except ClientError as exc:
            raise RemoteError(str(exc)) from None
        if got is None:
            raise RemoteError(f"no frame from the server within {self.timeout:g} s")
        got_kind, payload = got
        if got_kind == ERROR:
            raise RemoteError(payload.decode(errors="replace"))
        if got_kind == END:
            return None
        if got_kind != kind:
            raise RemoteError(f"unexpected frame {got_kind!r} from the server, expected {kind!r}")
        return payload

    def _read_observation(self) -> dict[str, float] | None:
        payload = self._expect(OBSERVATION)
        if payload is None:
            return None
        self._k, t, *values = self._observation.unpack(payload)
        self._last = {"time": t, **dict(zip(self.channels, values))}
        return self._last

    def reset(self) -> dict[str, float]:
        """The observation at t = 0 (a served run is one episode: once per connection)."""
        if self._k is not None:
            raise RuntimeError("a served run is one episode: connect again for another")
        observation = self._read_observation()
        if observation is None:
            raise RemoteError("the run ended before its first instant")
        return observation

    def step(self, commands: dict[str, float]) -> tuple[dict[str, float], bool]:
        """Send the command for the current instant (actuators not named: 0) and return the next
        observation and whether the run is over (then the observation is the last one)."""
        if self._k is None:
            raise RuntimeError("call reset() first")
        unknown = set(commands) - set(self.actuators)
        if unknown:
            raise KeyError(f"no actuator {sorted(unknown)[0]!r} (actuators: {', '.join(self.actuators)})")
        self.sock.sendall(frame(COMMAND, self._command.pack(self._k, *[float(commands.get(a, 0.0)) for a in self.actuators])))
        observation = self._read_observation()
        return (self._last, True) if observation is None else (observation, False)

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

"""``flexlink serve`` (``flexlink.remote``): a controller outside the process.

Mohamed 2005's hub PD run by a client (Python, and the C example where a compiler exists) in
place of ``hub_pd`` reproduces ``flexlink run``'s series and final state bit for bit in
lockstep; every bad client ends the run with exit status 4, one line naming the fault, an error
frame to the client and the outputs written up to that instant, marked incomplete. Servers bind
127.0.0.1 on a port the OS picks; every wait has a timeout.
"""

import importlib.util
import json
import math
import os
import queue
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS
from typer.testing import CliRunner

from flexlink import cli, recording, remote
from flexlink import scenario as scenario_mod
from flexlink.errors import ScenarioError
from flexlink.loop import Experiment

PD = SCENARIOS / "seed004_single_link_pd_chain.toml"
# the PD limited to the drive's torque limit (the actuator clamps there anyway, so the physics
# is the scenario's), so that the command it records is the clamped one a client must send
LIMITED = ["controllers.hub_pd.output_limit=0.156"]
DURATION = 0.3
WAIT = 60.0  # s, the bound on every join and read
EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "remote"


def pd_client(port: int) -> int:
    """The Python example client: hub_pd's law (flexlink/controllers/pid.py, the scenario's gains)."""
    spec = importlib.util.spec_from_file_location("pd_client", EXAMPLES / "pd_client.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    return example.run(port, timeout=WAIT)


def served(replace, client, overrides=LIMITED, duration=DURATION, observe=()):
    """The result and outcome of a lockstep run served to ``client(port)`` in this process."""
    scenario = scenario_mod.load(PD, overrides)
    exp, standing = remote.experiment(scenario, replace, None)
    server = remote.Server(exp, standing, timeout=WAIT, observe=observe)
    with running(server, duration) as box:
        client(server.port)
    return exp.result(), box["outcome"]


@contextmanager
def running(server, duration):
    """``server.serve(duration)`` in a thread while the block runs; its outcome in box["outcome"]."""
    box = {}
    thread = threading.Thread(target=lambda: box.update(outcome=server.serve(duration, accept_timeout=WAIT)), daemon=True)
    thread.start()
    yield box
    thread.join(WAIT)
    assert not thread.is_alive()


def assert_same(ours, theirs, keys):
    for key in keys:
        assert np.array_equal(ours.t(key), theirs.t(key)), key
        assert np.array_equal(ours[key], theirs[key]), key
    assert np.array_equal(ours.qpos, theirs.qpos) and np.array_equal(ours.qvel, theirs.qvel)


@pytest.fixture(scope="module")
def run_result():
    return Experiment.from_file(PD, LIMITED).run(DURATION)


def test_the_limit_only_clamps_what_the_drive_clamps():
    plain, limited = Experiment.from_file(PD).run(DURATION), Experiment.from_file(PD, LIMITED).run(DURATION)
    sensors = [k for k in plain.keys() if k.startswith("sensors/")]
    assert_same(plain, limited, sensors)
    assert np.abs(plain["controllers/hub_pd/drive"]).max() > 0.156  # the step saturates the drive


def test_python_client_in_place_of_hub_pd_reproduces_the_run_bit_for_bit(run_result):
    result, outcome = served(["hub_pd"], pd_client)
    assert outcome.complete and outcome.instants == round(DURATION * 1000) + 1
    assert sorted(result.keys()) == sorted(run_result.keys())
    assert_same(result, run_result, run_result.keys())


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) to build examples/remote/pd_client.c")
def test_c_client_in_place_of_hub_pd_reproduces_the_run_bit_for_bit(run_result, tmp_path):
    exe = tmp_path / "pd_client"
    subprocess.run(["cc", "-O2", "-std=c99", "-ffp-contract=off", "-o", str(exe), str(EXAMPLES / "pd_client.c"), "-lm"],
                   check=True, timeout=WAIT)
    ran = {}

    def c_client(port):
        ran["out"] = subprocess.run([str(exe), str(port)], capture_output=True, text=True, timeout=WAIT)

    result, outcome = served(["hub_pd"], c_client)
    assert ran["out"].returncode == 0, ran["out"].stderr
    assert outcome.complete and "done" in ran["out"].stdout
    assert_same(result, run_result, run_result.keys())


def test_zeros_with_nothing_replaced_reproduce_the_run(run_result):
    seen = []

    def zeros(port):
        with remote.Client("127.0.0.1", port, timeout=WAIT) as client:
            assert client.actuators == ["drive"] and client.channels[-1] == "hub_pd.drive"
            observation, done = client.reset(), False
            while not done:
                seen.append(observation["hub_pd.drive"])
                observation, done = client.step({})

    result, outcome = served([], zeros, observe=["hub_pd.drive"])
    assert outcome.complete
    assert_same(result, run_result, run_result.keys())
    assert not result["controllers/client/drive"].any()
    assert seen == result["controllers/hub_pd/drive"].tolist()  # the bus port asked for, at each instant


def test_the_python_client_raises_the_servers_error_frame():
    def overdriving(port):
        with remote.Client("127.0.0.1", port, timeout=WAIT) as client:
            client.reset()
            with pytest.raises(remote.RemoteError, match=r"command drive: 1 is outside the actuator's range"):
                client.step({"drive": 1.0})

    result, outcome = served(["hub_pd"], overdriving)
    assert not outcome.complete and "instant 0" in outcome.message
    assert len(result.t("sensors/hub_angle")) == 0  # the instant at t = 0 never completed


def test_two_replaced_controllers_on_one_actuator_take_the_command_once():
    # Mohamed 2005 with strain feedback: hub_pd and strain_fb both drive the motor
    scenario = scenario_mod.load(SCENARIOS / "seed004_single_link_strain_feedback_chain.toml")
    exp, standing = remote.experiment(scenario, ["hub_pd", "strain_fb"], None)
    server = remote.Server(exp, standing, timeout=WAIT)
    with running(server, 0.02) as box, remote.Client("127.0.0.1", server.port, timeout=WAIT) as client:
        assert client.actuators == ["drive"] and {"hub_angle", "hub_rate", "gauge_045"} <= set(client.channels)
        client.reset()
        done = False
        while not done:
            _, done = client.step({"drive": 0.01})
    assert box["outcome"].complete
    result = exp.result()
    assert (result["actuators/drive"] == 0.01).all()  # 0.01 + 0 from the second stand-in
    assert (result["controllers/hub_pd/drive"] == 0.01).all() and not result["controllers/strain_fb/drive"].any()


def test_a_served_clock_off_the_physics_steps_is_an_error_naming_clock():
    """The library names its arguments (``clock``, ``replace``); the CLI maps them to its options."""
    # with dt = "auto" the timestep fits every clock, the served one too; a fixed one may not
    scenario = scenario_mod.load(PD, ["simulation.dt=0.000125"])
    with pytest.raises(ScenarioError, match=r": clock 333: 1/rate = .* whole multiple of the timestep"):
        remote.experiment(scenario, ["hub_pd"], "333")
    with pytest.raises(ScenarioError, match=r": replace nothere: no controller 'nothere'"):
        remote.experiment(scenario, ["nothere"], None)
    with pytest.raises(ScenarioError, match=r": clock fast: a controller \(hub_pd\) or a rate"):
        remote.experiment(scenario, [], "fast")


def test_realtime_holds_the_last_command_past_a_deadline_and_counts_it():
    scenario = scenario_mod.load(PD)
    exp, standing = remote.experiment(scenario, [], None)
    server = remote.Server(exp, standing, realtime=True, timeout=WAIT)
    with running(server, 0.05) as box, remote.Client("127.0.0.1", server.port, timeout=WAIT) as client:
        observation, done = client.reset(), False
        while not done:
            k = round(observation["time"] * 1000)
            if k == 10:
                time.sleep(0.005)  # five periods late
            observation, done = client.step({"drive": (k + 1) * 1e-4})
    outcome = box["outcome"]
    assert outcome.complete and outcome.instants == 51 and outcome.missed >= 1
    sent = exp.result()["controllers/client/drive"]
    held = [k for k in range(51) if sent[k] != (k + 1) * 1e-4]
    assert 10 in held and len(held) == outcome.missed, (held, outcome.missed)
    assert all(sent[k] == (sent[k - 1] if k else 0.0) for k in held)  # the last command held (none yet: 0)
    assert len(outcome.lateness_s) == 51


# ---- bad clients, through the command line ---------------------------------------------------
@pytest.fixture
def serve(monkeypatch):
    """Start ``flexlink serve ARGS`` in process (a thread); its port and a function that waits
    for its end and returns the CliRunner result."""
    servers = queue.Queue()
    init = remote.Server.__init__

    def recorded(self, *args, **kwargs):
        init(self, *args, **kwargs)
        servers.put(self)

    monkeypatch.setattr(remote.Server, "__init__", recorded)

    def start(*args):
        box = {}
        thread = threading.Thread(target=lambda: box.update(out=CliRunner().invoke(cli.app, [str(a) for a in args])),
                                  daemon=True)
        thread.start()
        port = servers.get(timeout=WAIT).port

        def finished():
            thread.join(WAIT)
            assert not thread.is_alive()
            return box["out"]

        return port, finished

    return start


class Raw:
    """A hand-made client speaking docs/protocol.md byte by byte."""

    def __init__(self, port):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=WAIT)

    def frame(self):
        (n,) = struct.unpack("<I", self._exactly(4))
        body = self._exactly(n)
        return body[:1], body[1:]

    def _exactly(self, n):
        data = b""
        while len(data) < n:
            chunk = self.sock.recv(n - len(data))
            if not chunk:
                raise ConnectionError("closed")
            data += chunk
        return data

    def command(self, k, *values):
        body = b"C" + struct.pack(f"<Q{len(values)}d", k, *values)
        self.sock.sendall(struct.pack("<I", len(body)) + body)


GOOD = 5  # instants answered well before the fault

FAULTS = {  # name -> (what the client sends at instant GOOD, what the error names)
    "malformed frame": (lambda raw: raw.sock.sendall(b"\xff\xff\xff\xff" + b"junk"), "malformed frame: length 4294967295"),
    "wrong count": (lambda raw: raw.command(GOOD, 0.0, 0.0), "the instant and 1 values (drive), got 2 values"),
    "NaN": (lambda raw: raw.command(GOOD, math.nan), "command drive: nan is not a finite number"),
    "out of range": (lambda raw: raw.command(GOOD, 1.0), "command drive: 1 is outside the actuator's range [-0.156, 0.156]"),
    "disconnect": (lambda raw: raw.sock.close(), "the client disconnected"),
}


@pytest.mark.parametrize("fault", FAULTS)
def test_a_bad_client_ends_the_run_with_outputs_marked_incomplete(serve, tmp_path, monkeypatch, fault):
    send, message = FAULTS[fault]
    notes, note = [], recording.Recorder.note
    monkeypatch.setattr(recording.Recorder, "note", lambda self, text: (notes.append(text), note(self, text)))
    port, finished = serve("serve", PD, "--replace", "hub_pd", "--duration", "0.05", "--timeout", WAIT,
                           "--save", tmp_path / "run.rrd")
    raw = Raw(port)
    kind, hello = raw.frame()
    assert kind == b"H" and struct.unpack_from("<III", hello) == (1, 6, 1)  # 6 sensor channels, 1 actuator
    for k in range(GOOD):
        kind, obs = raw.frame()
        assert kind == b"O" and struct.unpack_from("<Q", obs) == (k,)
        raw.command(k, 0.0)
    assert raw.frame()[0] == b"O"
    send(raw)
    if fault != "disconnect":
        kind, text = raw.frame()
        assert kind == b"X" and message in text.decode()
        raw.sock.close()
    out = finished()
    assert out.exit_code == 4
    errors = [line for line in out.stderr.splitlines() if line.startswith("flexlink: error:")]
    assert len(errors) == 1 and message in errors[0] and "at t = 0.005 s" in errors[0] and "marked incomplete" in errors[0]
    assert sorted(os.listdir(tmp_path)) == ["run.metrics.json", "run.rrd"]  # whole files, no temporaries
    report = json.loads((tmp_path / "run.metrics.json").read_text())
    assert report["serve"]["complete"] is False and message in report["serve"]["ended"]
    assert report["serve"]["instants"] == GOOD + 1 and report["duration"] == pytest.approx(GOOD * 0.001)
    assert report["metrics"]["serve.instants"] == GOOD + 1
    assert (tmp_path / "run.rrd").stat().st_size > 0 and len(notes) == 1 and message in notes[0]


def test_a_second_client_is_refused_while_the_first_is_served(serve, tmp_path):
    port, finished = serve("serve", PD, "--replace", "hub_pd", "--duration", "0.02", "--timeout", WAIT,
                           "--metrics", tmp_path / "m.json")
    first = Raw(port)
    assert first.frame()[0] == b"H" and first.frame()[0] == b"O"
    kind, text = Raw(port).frame()
    assert kind == b"X" and "busy" in text.decode()
    for k in range(21):
        first.command(k, 0.0)
        kind, _ = first.frame()
    assert kind == b"E"
    out = finished()
    assert out.exit_code == 0, out.stderr
    report = json.loads((tmp_path / "m.json").read_text())
    assert report["serve"]["complete"] is True and report["serve"]["instants"] == 21


@pytest.mark.parametrize("args, named", [
    (["--clock", "333", "--set", "simulation.dt=0.000125"], "--clock 333: 1/rate"),
    (["--replace", "nothere"], "--replace nothere: no controller"),
    (["--observe", "hub_angle"], "--observe hub_angle: not a controller's bus port"),
])
def test_bad_serve_options_are_one_line_and_write_nothing(tmp_path, args, named):
    out = CliRunner().invoke(cli.app, ["serve", str(PD), *args, "--metrics", str(tmp_path / "m.json")])
    assert out.exit_code == 2 and named in out.stderr and len(out.stderr.splitlines()) == 1
    assert not list(tmp_path.iterdir())


def test_the_installed_script_serves_the_example_client(tmp_path):
    exe = Path(sys.executable).with_name("flexlink")
    server = subprocess.Popen([str(exe), "serve", str(PD), "--replace", "hub_pd", "--duration", "0.05", "--realtime",
                               "--metrics", str(tmp_path / "m.json"), *[a for o in LIMITED for a in ("--set", o)]],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = server.stdout.readline()  # serving ... on 127.0.0.1:PORT at 1000 Hz paced to the wall clock: ...
        assert " on 127.0.0.1:" in first and "paced to the wall clock" in first, server.stderr.read()
        port = int(first.split(" on 127.0.0.1:")[1].split()[0])
        assert pd_client(port) == 51
        out, err = server.communicate(timeout=WAIT)
    finally:
        server.kill()
    assert server.returncode == 0, err
    assert "served 51 instants" in out and "lateness against the wall clock" in out
    report = json.loads((tmp_path / "m.json").read_text())["serve"]
    assert report["complete"] and report["realtime"] and report["instants"] == 51

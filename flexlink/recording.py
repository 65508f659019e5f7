"""Layer 7: stream an experiment to a rerun recording, with a blueprint.

Entity paths, all on the ``sim_time`` timeline [s]:

* ``/sensors/<channel>``, ``/actuators/<name>`` — every series of the ``Result`` at its clock's
  full rate, sent in chunks of about one simulated second as the run goes; ``/controllers/<name>/reference`` and ``.../error``
  (reference minus first input) for controllers with a reference signal;
* ``/world/links/<name>`` — each link's centre line (line strip) with its deflection from its
  line at rest (qpos0, in the root frame: a hub's root offset included, so it starts where the
  model's first body does) magnified ``recording.magnification`` times (``drawn_centerline``);
  ``/world/bodies/<body>`` — the world pose of each body with rigid geoms (box, capsule,
  cylinder, sphere, ellipsoid, mesh; visible groups 0-2) drawn under ``/world/bodies/<body>/<geom>``;
  the links' own geoms are left out (the centre line draws them);
* ``/links/<name>/modal/q<i>`` — modal coordinates q_i = <phi_i, w> of the link's deflection on
  its first ``modes`` analytic modes (mass-normalised, sqrt(kg) m),
  ``flexlink.links.base.modal_projection``;
* ``/spectrum/<channel>`` — amplitude spectrum (bar chart over frequency [Hz]) of every link
  sensor channel, at the end (``recording.spectrum``), in dB re 1 micro-unit of the channel
  (``recording.spectrum_db``, ``spectrum_db``) or linear; ``/spectrum/<channel>/modes`` marks
  the link's analytic modes; ``/metrics`` — metrics (markdown table).

The 3D and modal frames stream during the run at ``recording.rate``: the first sample instant at
or after each multiple of 1 / rate; "auto" (``frame_rate``) keeps them from aliasing the modes
they show. The blueprint frames the arm in 3D (``camera``), groups the series by their unit
(``Instrument.unit``; titles from ``QUANTITIES``) and limits the spectra to the band of the
reported modes.
"""

from __future__ import annotations

import math
import os
import shutil
import socket
import sys
import threading
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import urlsplit

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from flexlink import metrics, report_text
from flexlink.instruments.sensors import LinkSensorConfig
from flexlink.link_modes import analytic_modes
from flexlink.links.base import modal_projection

TIMELINE = "sim_time"
FRAMES_PER_PERIOD = 4  # auto recording rate: at least this many frames per period of the highest mode
SPECTRUM_BAND = 1.5  # spectra shown up to this multiple of the highest reported mode
CAMERA_DISTANCE = 2.6  # radii of the framed disc: it fills the 3D view (rerun's field of view, measured)
VISIBLE_GROUPS = 3  # MuJoCo's viewer shows geom groups 0, 1, 2 by default
LINE_RADIUS = rr.Radius.ui_points(3.0)
LINK_COLOR = (191, 153, 77)  # the chain's geom colour
MODE_COLOR = (230, 80, 80)  # the modes marked on the spectra
MODE_WIDTH = 0.005  # their bars' width, of the spectrum's band
DB_REFERENCE = 1e-6  # spectra in dB re 1 micro-unit of the channel (dB re 1 uV for a voltage: "dBuV")
LEGEND_MAX = 4  # a panel with more series hides its legend (the names show on hover)
GRID_COLUMNS = 3  # time-series panels per row at most
HUB_COLOR = (153, 153, 166, 160)  # the rigid hub a link is clamped to, translucent over the model's own geoms
HUB_THICKNESS = 0.2  # of its radius
CONNECT_TIMEOUT_S = 3.0  # a running viewer answers a TCP connect at once
FLUSH_TIMEOUT_S = 10.0  # rerun's flush waits forever for a viewer that never connects (rerun issue #12620)
DISCONNECT_TIMEOUT_S = 8.0  # rerun's own last connection attempt on disconnect takes 5 s
G = mujoco.mjtGeom


# the quantity a unit measures, for the panels' titles: series are grouped by unit
QUANTITIES = {
    "rad": "angle", "rad/s": "angular rate", "m": "displacement", "m/s": "velocity", "m/s^2": "acceleration",
    "V": "voltage", "sqrt(kg) m": "modal coordinate", "N m": "torque", "N": "force", "A": "current",
}


class RecordingError(Exception):
    """A sink that cannot be opened; one line naming it."""


def viewer_executable() -> str | None:
    """The ``rerun`` viewer of this environment (next to the interpreter), else on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.is_file() else shutil.which("rerun")


def check_display(who: str) -> None:
    """Raise ``RecordingError`` (one line starting with ``who``) where a viewer window cannot
    open: on Linux neither an X11 nor a Wayland display is set (rerun would print its windowing
    library's raw errors)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RecordingError(f"{who}: no display for the viewer (DISPLAY and WAYLAND_DISPLAY are unset): save the "
                             "recording to a file and open it where there is a screen, or run under xvfb-run")


def check_listening(url: str) -> None:
    """Raise ``RecordingError`` (one line naming ``url``) unless something accepts a TCP
    connection at the viewer address of ``url`` (``rerun+http://host:port/proxy``) within
    CONNECT_TIMEOUT_S: rerun's own client retries in the background and its flush blocks."""
    parts = urlsplit(url)
    try:
        port = parts.port or (443 if parts.scheme.endswith("https") else 80)
    except ValueError as exc:
        raise RecordingError(f"{url}: not a viewer address ({exc}), e.g. rerun+http://127.0.0.1:9876/proxy") from None
    if not parts.scheme.startswith("rerun") or not parts.hostname:
        raise RecordingError(f"{url}: not a viewer address, e.g. rerun+http://127.0.0.1:9876/proxy")
    try:
        socket.create_connection((parts.hostname, port), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else exc.strerror or str(exc)
        raise RecordingError(f"{url}: no viewer listening at {parts.hostname}:{port} ({reason}): start one "
                             "with `rerun`, or save the recording to a file") from None


def _part(name: str) -> str:
    return rr.escape_entity_path_part(name)


def _geom_shape(model: mujoco.MjModel, g: int):
    """The rerun archetype of geom g in its own frame, or None for unsupported types."""
    kind, size = model.geom_type[g], model.geom_size[g]
    color = (255 * model.geom_rgba[g]).astype(np.uint8)
    solid = rr.components.FillMode.Solid
    if kind == G.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode=solid)
    if kind == G.mjGEOM_CAPSULE:  # MuJoCo: centred, along z; rerun: from the origin along +z
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]], colors=[color])
    if kind == G.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color], fill_mode=solid)
    if kind in (G.mjGEOM_SPHERE, G.mjGEOM_ELLIPSOID):
        half = [size[0]] * 3 if kind == G.mjGEOM_SPHERE else size
        return rr.Ellipsoids3D(half_sizes=[half], colors=[color], fill_mode=solid)
    if kind == G.mjGEOM_MESH:
        m = model.geom_dataid[g]
        v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
        f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
        return rr.Mesh3D(vertex_positions=model.mesh_vert[v0 : v0 + nv], triangle_indices=model.mesh_face[f0 : f0 + nf],
                         albedo_factor=color)
    return None


def _link_bodies(model: mujoco.MjModel, links) -> set[int]:
    """Bodies a link builds: in the subtree of its root and named ``<link>_...``."""
    out = set()
    for name, link in links.items():
        for b in range(model.nbody):
            a = b
            while a > 0 and a != link.root_id:
                a = model.body_parentid[a]
            if a == link.root_id and model.body(b).name.startswith(f"{name}_"):
                out.add(b)
    return out


class Recorder:
    """Streams an ``Experiment`` to a ``rr.RecordingStream``: ``on_sample`` during the run
    (3D and modal frames at the recording rate), ``finish`` with its ``Result`` and metrics."""

    def __init__(self, exp, stream: rr.RecordingStream):
        self.exp, self.stream = exp, stream
        spec = exp.scenario.recording
        self.rate = frame_rate(exp)
        self.period, self.magnification = 1.0 / self.rate, spec.magnification
        self.next_frame = 0.0
        self.filters = {name: modal_projection(link, analytic_modes(exp.rig, name)) for name, link in exp.rig.links.items()}
        self.band = SPECTRUM_BAND * highest_mode_hz(exp)
        self.rest = rest_centerlines(exp.rig)
        self.bodies = self._log_geoms()
        stream.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    def _log_geoms(self) -> dict[int, str]:
        """Log the rigid geoms once in their bodies' frames; return the moving bodies' paths."""
        model = self.exp.rig.model
        skip = _link_bodies(model, self.exp.rig.links)
        bodies = {}
        for g in range(model.ngeom):
            b = model.geom_bodyid[g]
            shape = _geom_shape(model, g)
            if b in skip or shape is None or model.geom_group[g] >= VISIBLE_GROUPS or model.geom_rgba[g, 3] == 0:
                continue
            body = f"/world/bodies/{_part(model.body(b).name or f'body{b}')}"
            path = f"{body}/{_part(model.geom(g).name or f'geom{g}')}"
            q = model.geom_quat[g]
            self.stream.log(path, rr.Transform3D(translation=model.geom_pos[g], quaternion=rr.Quaternion(xyzw=[*q[1:], q[0]])),
                            shape, static=True)
            if b != 0:
                bodies[b] = body
        for name, (b, radius) in hub_discs(self.exp).items():
            body = f"/world/bodies/{_part(model.body(b).name or f'body{b}')}"
            self.stream.log(f"{body}/{_part(name)}_hub", rr.Cylinders3D(
                lengths=[HUB_THICKNESS * radius], radii=[radius], colors=[HUB_COLOR], fill_mode=rr.components.FillMode.Solid),
                static=True)
            if b != 0:
                bodies[b] = body
        return bodies

    def on_sample(self, t: float, data: mujoco.MjData) -> None:
        """Log a frame if t has reached the next multiple of the recording period."""
        if t < self.next_frame - 1e-9 * self.period:
            return
        self.next_frame = (math.floor(t / self.period + 1e-9) + 1) * self.period
        s = self.stream
        s.set_time(TIMELINE, duration=t)
        for b, path in self.bodies.items():
            s.log(path, rr.Transform3D(translation=data.xpos[b], mat3x3=data.xmat[b].reshape(3, 3)))
        for name, link in self.exp.rig.links.items():
            world = drawn_centerline(link, data, self.rest[name], self.magnification)
            s.log(f"/world/links/{_part(name)}", rr.LineStrips3D([world], radii=LINE_RADIUS, colors=[LINK_COLOR]))
            xg, P = self.filters[name]
            for i, q in enumerate(P @ link.curvature(data, xg)):
                s.log(f"/links/{_part(name)}/modal/q{i + 1}", rr.Scalars(q))

    def on_series(self, chunk: dict) -> None:
        """Send the newest rows of the full-rate series (``Experiment.run(on_series=...)``)."""
        for key, series in chunk.items():
            if len(series.t):
                self._series(f"/{key}", series.t, series.values)

    def finish(self, result, values: dict) -> None:
        """Send the controllers' references and errors, the spectra of the link sensors and the
        metrics beside the paper's figures (the series went out during the run)."""
        s = self.stream
        for name, track in metrics.tracking(self.exp, result).items():
            self._series(f"/controllers/{_part(name)}/reference", track.t, track.reference)
            self._series(f"/controllers/{_part(name)}/error", track.t, track.error)
        spec = self.exp.scenario.recording
        if spec.spectrum:
            for channel, sensor in link_channels(self.exp):
                t = result.t(f"sensors/{channel}")
                if len(t) > 1:
                    f, a = metrics.amplitude_spectrum(t, result[f"sensors/{channel}"])
                    f, a = f[f <= self.band], a[f <= self.band]
                    bars = spectrum_db(a) if spec.spectrum_db else a
                    s.log(f"/spectrum/{_part(channel)}", rr.BarChart(bars.astype(np.float32), abscissa=f.astype(np.float32)),
                          static=True)
                    modes = analytic_modes(self.exp.rig, sensor.config.link).hz
                    modes = modes[modes <= self.band]
                    s.log(f"/spectrum/{_part(channel)}/modes", rr.BarChart(
                        np.full(len(modes), bars.max(), np.float32), abscissa=modes.astype(np.float32), color=MODE_COLOR,
                        widths=np.full(len(modes), self.band * MODE_WIDTH, np.float32)), static=True)
        rows = report_text.paper_table(metrics.paper_rows(values, self.exp.scenario.paper))
        table = ["| metric | simulated | paper | error % |", "|---|---|---|---|"]
        table += ["| " + " | ".join(row) + " |" for row in rows]
        s.log("/metrics", rr.TextDocument("\n".join(table), media_type=rr.MediaType.MARKDOWN), static=True)

    def note(self, text: str) -> None:
        """A remark on the run as a whole, under ``/notes``."""
        self.stream.log("/notes", rr.TextDocument(text), static=True)

    def _series(self, path: str, t: np.ndarray, y: np.ndarray) -> None:
        self.stream.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                                 columns=rr.Scalars.columns(scalars=y))


def spectrum_db(a: np.ndarray) -> np.ndarray:
    """Amplitudes in dB re ``DB_REFERENCE`` (1 micro-unit), 20 log10(a / a_ref), at least 0 so
    that the bars stand up from the axis (a 1 uV line shows 0 dB, 1 V 120 dB)."""
    with np.errstate(divide="ignore"):
        return np.maximum(20.0 * np.log10(np.asarray(a) / DB_REFERENCE), 0.0)


def spectrum_unit(unit: str, db: bool) -> str:
    """The bracket of a spectrum's title: "[dB re 1 uV]" (``spectrum_db``, a micro sign) or "[V]"."""
    unit = unit or "unit"
    return f"[dB re 1 \u00b5{f'({unit})' if ' ' in unit else unit}]" if db else f"[{unit}]"


def link_channels(exp) -> list[tuple[str, object]]:
    """(channel, sensor) of the sensors mounted on a link (``metrics.vibration_channels``)."""
    return [(ch, s) for s in exp.sensors.values() if isinstance(s.config, LinkSensorConfig) for ch in s.channel_names()]


def hub_discs(exp) -> dict[str, tuple[int, float]]:
    """(body, radius) of the rigid hub of each link on a hub root with an offset a_h: a disc
    about the hub body's origin reaching the link's root body as the model places it (a_h);
    the arms' own hub geoms may be smaller (seed 004's model draws 0.02 m for its 0.075 m hub)."""
    model = exp.rig.model
    out = {}
    for name, link in exp.rig.links.items():
        if getattr(exp.scenario.links[name].root, "offset", 0.0) > 0.0:
            out[name] = (int(model.body_parentid[link.root_id]), float(np.linalg.norm(model.body_pos[link.root_id][:2])))
    return out


def rest_centerlines(rig) -> dict[str, np.ndarray]:
    """Each link's centre line at qpos0 in its root frame (the line its deflection is drawn from):
    a hub's root offset and the link's mount are in it, as the model builds them."""
    data = mujoco.MjData(rig.model)
    mujoco.mj_forward(rig.model, data)
    return {name: link.centerline(data)[1] for name, link in rig.links.items()}


def drawn_centerline(link, data: mujoco.MjData, rest: np.ndarray, magnification: float) -> np.ndarray:
    """World points of the link's centre line, its displacement from the ``rest`` line (root
    frame) magnified: rest + m (p - rest), so at rest, and at its unmoving root, it is the
    model's own line."""
    points = link.centerline(data)[1]
    drawn = rest + magnification * (points - rest)
    return data.xpos[link.root_id] + drawn @ data.xmat[link.root_id].reshape(3, 3).T


def highest_mode_hz(exp) -> float:
    """The highest of the modes the links report (``modes`` per link, the analytic ones the
    modal coordinates are taken on)."""
    return max(float(analytic_modes(exp.rig, name).hz.max()) for name in exp.rig.links)


def frame_rate(exp) -> float:
    """``recording.rate``, or with "auto" the fastest sample clock divided by the largest whole
    number that keeps at least FRAMES_PER_PERIOD frames per period of the highest reported mode
    (frames land on sample instants, so no faster than that clock)."""
    rate = exp.scenario.recording.rate
    if rate != "auto":
        return float(rate)
    fastest = 1.0 / (exp.clocks[0].period * exp.dt)
    return fastest / max(1, math.floor(fastest / (FRAMES_PER_PERIOD * highest_mode_hz(exp))))


def camera(exp) -> rrb.EyeControls3D:
    """An eye above and in front of the arm, looking at the centre of its bounding box at qpos0
    (links' centre lines and rigid bodies), far enough to see the disc around it that a link
    swinging about its root can reach (radius: the box's half diagonal, at least the longest
    link), z up: the arms move in the x-y plane."""
    model = exp.rig.model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    points = [data.xpos[1:]]
    for link in exp.rig.links.values():
        centre_line = link.centerline(data)[1]
        points.append(data.xpos[link.root_id] + centre_line @ data.xmat[link.root_id].reshape(3, 3).T)
    points = np.vstack(points)
    low, high = points.min(axis=0), points.max(axis=0)
    centre = (low + high) / 2
    radius = max(float(np.linalg.norm(high - low)) / 2, *(link.beam.length for link in exp.rig.links.values()))
    view = np.array([0.0, -0.6, 1.0])
    return rrb.EyeControls3D(position=centre + CAMERA_DISTANCE * radius * view / np.linalg.norm(view),
                             look_target=centre, eye_up=[0.0, 0.0, 1.0])


def title(unit: str, otherwise: str) -> str:
    """A panel's title: the quantity its unit measures and the unit ("angle [rad]"), the unit
    alone where ``QUANTITIES`` does not name it, ``otherwise`` without a unit."""
    if not unit:
        return otherwise
    return f"{QUANTITIES[unit]} [{unit}]" if unit in QUANTITIES else f"[{unit}]"


def _series_view(name: str, paths: list[str]) -> rrb.TimeSeriesView:
    """A time-series panel of ``paths``; beyond LEGEND_MAX series without a legend, which would
    overflow it."""
    legend = None if len(paths) <= LEGEND_MAX else rrb.PlotLegend(visible=False)
    return rrb.TimeSeriesView(origin="/", contents=paths, name=name, plot_legend=legend)


def _by_unit(pairs, otherwise: str, prefix: str = "") -> list[rrb.TimeSeriesView]:
    """One panel per unit of the (path, unit) pairs, in order of first appearance."""
    return [_series_view(prefix + title(unit, otherwise), paths) for unit, paths in _grouped(pairs).items()]


def _grouped(pairs) -> dict[str, list[str]]:
    """The paths of (path, unit) pairs by unit, in order of first appearance."""
    groups: dict[str, list[str]] = {}
    for path, unit in pairs:
        groups.setdefault(unit, []).append(path)
    return groups


def _panels(exp) -> list:
    """Time-series views, each of one unit (``Instrument.unit``): the sensor channels, the
    actuator commands, the controllers' references and errors (in their first input's unit),
    and the signals the controllers publish on the bus (their ports besides the commands, which
    the command panels show as they act)."""
    units = {f"sensors/{ch}": s.unit() for s in exp.sensors.values() for ch in s.channel_names()}
    views = _by_unit(((f"/sensors/{_part(ch)}", s.unit()) for s in exp.sensors.values() for ch in s.channel_names()),
                     "sensors (no unit given)")
    views += _by_unit(((f"/actuators/{_part(n)}", a.unit()) for n, a in exp.actuators.items()),
                      "commands (no unit given)", "command: ")
    tracked = [(f"/controllers/{_part(name)}/{series}", units.get(exp.slot_keys[exp.slots[c.inputs[0]]], ""))
               for name, c in exp.controllers.items()
               if getattr(c.config, "reference", None) is not None and c.inputs for series in ("reference", "error")]
    views += [_series_view(f"reference, error [{unit}]" if unit else "reference, error", paths)
              for unit, paths in _grouped(tracked).items()]
    signals = [f"/controllers/{_part(name)}/{_part(port)}" for name, c in exp.controllers.items()
               for port in c.signal_names()]
    if signals:
        views.append(_series_view("bus signals (units of their controller)", signals))
    return views


def _rows(panels: list) -> list:
    """The panels in rows of at most GRID_COLUMNS, as even as can be, so no cell stays empty."""
    n = len(panels)
    rows = max(1, math.ceil(n / GRID_COLUMNS))
    sizes = [n // rows + (i < n % rows) for i in range(rows)]
    starts = np.cumsum([0, *sizes])
    return [rrb.Horizontal(*panels[a:b]) for a, b in zip(starts[:-1], starts[1:]) if b > a]


def blueprint(exp) -> rrb.Blueprint:
    """The arm in 3D (framed by ``camera``) beside the time series grouped by unit, the
    modal coordinates, and tabs with the spectra (up to SPECTRUM_BAND x the highest reported
    mode, the link's modes marked) and the metrics."""
    spec = exp.scenario.recording
    spectra = [rrb.BarChartView(origin=f"/spectrum/{_part(ch)}", name=f"{ch} {spectrum_unit(s.unit(), spec.spectrum_db)}",
                                plot_legend=rrb.PlotLegend(visible=False))
               for ch, s in link_channels(exp)] if spec.spectrum else []
    modal = [f"/links/{_part(name)}/modal/q{i + 1}" for name in exp.rig.links for i in range(len(analytic_modes(exp.rig, name).hz))]
    panels = _panels(exp)
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(origin="/world", name="arm", eye_controls=camera(exp)),
        rrb.Vertical(
            rrb.Vertical(*_rows(panels)),
            _series_view("modal coordinates [sqrt(kg) m]", modal),
            rrb.Tabs(*spectra, rrb.TextDocumentView(origin="/metrics", name="metrics")),
            row_shares=[3, 1, 1.2],
        ),
        column_shares=[1, 1],
    ), collapse_panels=True)


@contextmanager
def record(exp, *, save: Path | None = None, spawn: bool = False, connect: str | None = None,
           lost: list[str] | None = None):
    """A ``Recorder`` on a new stream with one sink: the file ``save``, a spawned viewer, or a
    running viewer at the gRPC URL ``connect``. Flushed and closed on exit, also on error. A
    viewer (not a file) that fails at the end appends its one-line error to ``lost`` if given,
    instead of raising, so that a finished simulation keeps its metrics."""
    if spawn:
        check_display("spawn")
    if connect is not None:
        check_listening(connect)
    bp = blueprint(exp)  # before the stream: a stream dropped before its sink is set warns of lost data
    stream = rr.RecordingStream("flexlink")
    stream.set_log_time_enabled(False)
    sink = str(save) if save is not None else "spawn" if spawn else connect
    try:
        if save is not None:
            stream.save(save, default_blueprint=bp)
        elif spawn:
            exe = viewer_executable()
            if exe is None:
                raise RecordingError("spawn: no rerun viewer found (install rerun-sdk)")
            rr.spawn(executable_path=exe, recording=stream, default_blueprint=bp)
        else:
            stream.connect_grpc(connect, default_blueprint=bp)
    except (RuntimeError, ValueError, OSError) as exc:
        _disconnect(stream, save is None)
        raise RecordingError(f"{sink}: cannot open the recording: {exc}") from None
    stream.send_recording_name(exp.scenario.name)
    try:
        yield Recorder(exp, stream)
        try:
            stream.flush(timeout_sec=FLUSH_TIMEOUT_S if save is None else 1e38)  # a file: as long as it takes
        except RuntimeError as exc:  # e.g. the viewer went away, or stopped reading
            message = f"{sink}: cannot send the recording: {exc}"
            if save is not None or lost is None:
                raise RecordingError(message) from None
            lost.append(message)
    finally:
        _disconnect(stream, save is None)


def _disconnect(stream: rr.RecordingStream, network: bool) -> None:
    """Close the stream's sink. A viewer that accepted the connection and then fell silent
    makes rerun's disconnect, and its exit handler, wait forever: a network sink is closed in a
    daemon thread given DISCONNECT_TIMEOUT_S, after which the stream is abandoned (what it had
    not sent is lost) and rerun's exit handler unregistered, so that the process can end."""
    if not network:
        stream.disconnect()
        return
    closing = threading.Thread(target=stream.disconnect, name="rerun-disconnect", daemon=True)
    closing.start()
    closing.join(DISCONNECT_TIMEOUT_S)
    if closing.is_alive():
        rr.unregister_shutdown()

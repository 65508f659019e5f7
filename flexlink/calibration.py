"""Model updating: fit a scenario's physical parameters to a rig's measured modes and
frequency responses.

A target file names the measured data (natural frequencies of a link's in-plane bending modes
by mode number, each with its uncertainty; optionally their damping ratios) and the free
parameters: any scenario key (as ``--set`` names it) with bounds and a scale. The fit is bounded
least squares (``scipy.optimize.least_squares``, trust region reflective) on the fast model,
the modes of the rig's linearisation (``Rig.bending_modes``, what ``flexlink modes`` prints),
of the normalised residuals r_i = (f_model,i - f_i) / sigma_i, sigma_i = u_i f_i.

Uncertainty (Gauss-Newton, e.g. Bard 1974 ch. 7): with J = dr/dtheta at the optimum (theta: the
parameter, or its natural log on a log scale), the covariance of theta is (J^T J)^-1, from the
singular values of J (a direction with s < RCOND s_max has no bound: infinite variance); the
standard error of a log-scaled value p is p sigma_theta. The residuals are scaled by the data's
uncertainty, never by their own spread: a fit that leaves residuals beyond it says so.
A parameter is *not determined by the data* when its +-2 sigma interval is wider than its
bounds (4 sigma_theta > theta_max - theta_min): then the data could move it anywhere it is
allowed to go, whatever value the optimiser stopped at.

Frequency-response data (``[[response]]``: gains, optionally phases, between an actuator's
command and a sensor channel at given frequencies) are compared with the rig's linearisation
(``flexlink.lti.linearize``, what ``flexlink lti`` gives: exact for the linear model, the
electrical chain's gain and filters included) evaluated at j omega. A gain's residual is taken
on a log scale, r = ln(|H_model| / |H|) / u (u the relative uncertainty: near a resonance gains
span decades), a phase's wrapped to (-180, 180] deg, r = (angle H_model - angle H) / sigma.
"""

from __future__ import annotations

import copy
import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import scipy.linalg
import scipy.optimize
from pydantic import Field, ValidationError, model_validator

from flexlink import lti, validation
from flexlink import scenario as scenario_mod
from flexlink.errors import ScenarioError, keyed
from flexlink.loop import Experiment

DIFF_STEP = 1e-4  # Jacobian step, relative to max(1, |theta|)
RCOND = 1e-10  # singular values of J below RCOND x the largest: no information in that direction
Positive = Annotated[float, Field(gt=0)]


class Measured(scenario_mod.Strict):
    """Natural frequencies [Hz] of one link's in-plane bending modes by mode number (1: the
    first elastic mode), with a relative standard uncertainty [%] (one for all or one each);
    optionally the modes' damping ratios with theirs."""

    link: str
    modes: Annotated[list[Annotated[int, Field(ge=1)]], Field(min_length=1)]
    frequencies_hz: list[Positive]
    uncertainty_pct: Positive | list[Positive]
    damping_ratios: list[Annotated[float, Field(gt=0, lt=1)]] | None = None
    damping_uncertainty_pct: Positive | list[Positive] = 20.0
    source: str

    @model_validator(mode="after")
    def _lengths(self):
        if len(set(self.modes)) != len(self.modes):
            raise ValueError("modes must be different mode numbers")
        _check_lengths(self, ("frequencies_hz", "uncertainty_pct", "damping_ratios", "damping_uncertainty_pct"),
                       len(self.modes), "modes")
        return self

    def each(self, key: str) -> np.ndarray:
        return np.broadcast_to(np.asarray(getattr(self, key), float), (len(self.modes),))


def _check_lengths(table, keys, n: int, what: str) -> None:
    """Each of the table's ``keys`` that is a list has n values (one per mode or frequency)."""
    for key in keys:
        value = getattr(table, key)
        if isinstance(value, list) and len(value) != n:
            raise ValueError(f"{key} has {len(value)} values for {n} {what}")


class Response(scenario_mod.Strict):
    """A measured frequency response from an actuator's command (``input``) to a sensor
    channel (``output``, as ``flexlink lti`` names them): gains |H| [the channel's unit per the
    command's] at ``frequencies_hz`` with a relative standard uncertainty [%] (one for all or
    one each); optionally phases [deg] with a standard uncertainty [deg]. In a target file,
    ``csv = "FILE"`` gives the frequencies, gains and phases as columns (``_csv_columns``)."""

    input: str
    output: str
    frequencies_hz: Annotated[list[Positive], Field(min_length=1)]
    gain: list[Positive]
    uncertainty_pct: Positive | list[Positive]
    phase_deg: list[float] | None = None
    phase_uncertainty_deg: Positive | list[Positive] = 5.0
    source: str

    @model_validator(mode="after")
    def _lengths(self):
        _check_lengths(self, ("gain", "uncertainty_pct", "phase_deg", "phase_uncertainty_deg"),
                       len(self.frequencies_hz), "frequencies")
        return self

    def each(self, key: str) -> np.ndarray:
        return np.broadcast_to(np.asarray(getattr(self, key), float), (len(self.frequencies_hz),))


class Free(scenario_mod.Strict):
    """A free parameter: bounds and a scale (log: fitted in ln p, for positive quantities that
    span decades, e.g. a clamp's stiffness); ``initial`` defaults to the scenario's value, or
    the bounds' (geometric) mean where it has none or it lies outside."""

    min: float
    max: float
    scale: Literal["linear", "log"] = "linear"
    initial: float | None = None

    @model_validator(mode="after")
    def _bounds(self):
        if not self.min < self.max:
            raise ValueError(f"needs min < max, got min = {self.min:g}, max = {self.max:g}")
        if self.scale == "log" and self.min <= 0:
            raise ValueError(f"a log scale needs min > 0, got {self.min:g}")
        if self.initial is not None and not self.min <= self.initial <= self.max:
            raise ValueError(f"initial {self.initial:g} lies outside [{self.min:g}, {self.max:g}]")
        return self

    def to_theta(self, p):
        return np.log(p) if self.scale == "log" else p

    def to_value(self, theta):
        return float(np.exp(theta) if self.scale == "log" else theta)


class Target(scenario_mod.Strict):
    """``fixed``: scenario keys set before the fit and kept (the model the data are fitted
    with, e.g. a tip body where the base has a free tip); ``free``: the fitted ones."""

    measured: list[Measured] = []
    response: list[Response] = []
    free: Annotated[dict[str, Free], Field(min_length=1)]
    fixed: dict[str, Any] = {}

    @model_validator(mode="after")
    def _some_data(self):
        if not self.measured and not self.response:
            raise ValueError("give measured data: [[measured]] (modes) or [[response]] (a frequency response)")
        return self


CSV_COLUMNS = ("frequency_hz", "gain", "phase_deg")  # a response CSV's header names (phase optional)


def _csv_columns(path: Path) -> dict[str, list[float]]:
    """The columns of a response CSV: one header line naming ``CSV_COLUMNS`` (frequency_hz and
    gain required), then one row of numbers per frequency; lines starting with # are comments."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read: {getattr(exc, 'strerror', None) or 'not UTF-8 text'}") from None
    rows = [(n, row) for n, row in enumerate(csv.reader(lines), 1) if row and not row[0].lstrip().startswith("#")]
    if not rows:
        raise ValueError("is empty")
    header = [h.strip() for h in rows[0][1]]
    unknown = [h for h in header if h not in CSV_COLUMNS]
    missing = [h for h in CSV_COLUMNS[:2] if h not in header]
    if unknown or missing or len(set(header)) != len(header):
        raise ValueError(f"line {rows[0][0]}: the header must name {', '.join(CSV_COLUMNS[:2])} and optionally "
                         f"{CSV_COLUMNS[2]}, each once; got {', '.join(header)}")
    if len(rows) < 2:
        raise ValueError("has no data rows")
    columns = {h: [] for h in header}
    for n, row in rows[1:]:
        try:
            values = [float(v) for v in row]
        except ValueError:
            values = []
        if len(values) != len(header) or not all(math.isfinite(v) for v in values):
            raise ValueError(f"line {n}: needs {len(header)} finite numbers, got {','.join(row)!r}")
        for h, v in zip(header, values):
            columns[h].append(v)
    return columns


def _response_csvs(path: Path, data: dict) -> list[str]:
    """Each ``[[response]]`` table's ``csv`` (a file name, relative to the target file) read into
    its frequencies_hz, gain and phase_deg; the problems as ``file: key: message`` lines."""
    problems = []
    tables = data.get("response")
    for k, table in enumerate(tables if isinstance(tables, list) else []):
        if not isinstance(table, dict) or "csv" not in table:
            continue
        name, key = table.pop("csv"), f"response[{k}].csv"
        given = [c for c in ("frequencies_hz", "gain", "phase_deg") if c in table]
        if not isinstance(name, str) or given:
            problems.append(f"{path}: {key}: " + (f"give the data in the CSV or as {', '.join(given)}, not both"
                                                   if given else "must be a file name"))
            continue
        try:
            columns = _csv_columns(path.parent / name)
        except ValueError as exc:
            problems.append(f"{path}: {key}: {name}: {exc}")
            continue
        table |= {"frequencies_hz": columns["frequency_hz"], "gain": columns["gain"]}
        if "phase_deg" in columns:
            table["phase_deg"] = columns["phase_deg"]
    return problems


def load_target(path: str | Path) -> Target:
    """The validated target file (response CSVs read in); every problem one ``file: key: message`` line."""
    path = Path(path)
    data = scenario_mod.read_toml(path, "target")
    problems = _response_csvs(path, data)
    if problems:  # without its data, the table's other problems would only repeat them
        raise ScenarioError("\n".join(problems))
    problems = validation.number_problems(str(path), data)
    target = None
    try:
        target = Target.model_validate(data)
    except ValidationError as exc:
        problems += validation.validation_problems(str(path), data, exc)
    if problems:
        raise ScenarioError("\n".join(problems))
    return target


@dataclass
class Fit:
    """The fitted values and their standard errors (by key), the correlation matrix (keys in
    order), the data with the model's values before and after, and the parameters the data do
    not determine."""

    keys: list[str]
    values: np.ndarray
    fixed: dict[str, Any]
    stderr: np.ndarray
    correlation: np.ndarray
    rows: list[dict]  # per datum: link, mode, quantity, measured, sigma, before, after, source
    unidentifiable: list[str]
    at_bounds: list[str]
    scales: list[str]
    bounds: list[tuple[float, float]]
    evaluations: int

    @property
    def residuals_pct(self) -> list[float | None]:
        """model / measured - 1 [%] per datum (None for a phase: its residual in degrees is in ``rows``)."""
        return [None if r["quantity"] == "phase_deg" else 100.0 * (r["after"] / r["measured"] - 1.0) for r in self.rows]

    @property
    def normalised(self) -> np.ndarray:
        return normalised_residuals(self.rows, [r["after"] for r in self.rows])

    @property
    def beyond_uncertainty(self) -> list[dict]:
        """The data the fitted model misses by more than their uncertainty."""
        return [r for r, z in zip(self.rows, self.normalised) if abs(z) > 1.0]

    def summary(self) -> dict:
        """What ``--json`` prints."""
        return {
            "parameters": {k: {"value": float(v), "stderr": float(s) if np.isfinite(s) else None}
                           for k, v, s in zip(self.keys, self.values, self.stderr)},
            "residuals_pct": self.residuals_pct,
            "unidentifiable": self.unidentifiable,
            "correlation": np.where(np.isfinite(self.correlation), self.correlation, None).tolist(),
            "at_bounds": self.at_bounds,
            "data": self.rows,
            "chi_square": float(np.sum(self.normalised**2)),
        }


class Model:
    """The fast model of a scenario with values for the free keys: its rig's bending modes
    (instruments attached, no controllers) and, for response data, its linearisation, at the
    timestep the base scenario chose (neither depends on it; choosing it is most of a build's cost)."""

    def __init__(self, scenario_path: str | Path, target: Target, target_source: str):
        self.path, self.target, self.target_source = Path(scenario_path), target, target_source
        self.base = scenario_mod.read_layers(self.path)
        self.base.pop("controllers", None)
        for key, value in target.fixed.items():
            scenario_mod.assign(self.base, key.split("."), value, target_source, f"fixed.{key}")
        base = self._experiment(self.base)
        self.dt = float(base.rig.model.opt.timestep)
        for k, m in enumerate(target.measured):
            if m.link not in base.rig.links:
                raise keyed(target_source, f"measured[{k}].link", f"no link {m.link!r} in {self.path} "
                            f"(links: {', '.join(base.rig.links)})")
            count = len(base.rig.bending_modes(m.link)[1])
            if max(m.modes) > count:
                raise keyed(target_source, f"measured[{k}].modes", f"link {m.link!r} has {count} in-plane bending modes")
        for k, r in enumerate(target.response):
            if r.input not in base.actuators:
                raise keyed(target_source, f"response[{k}].input", f"no actuator {r.input!r} in {self.path} "
                            f"(actuators: {', '.join(base.actuators) or 'none'})")
            if r.output not in base.channels:
                raise keyed(target_source, f"response[{k}].output", f"no sensor channel {r.output!r} in {self.path} "
                            f"(channels: {', '.join(base.channels) or 'none'})")
        self.inputs = list(dict.fromkeys(r.input for r in target.response))
        self.outputs = list(dict.fromkeys(r.output for r in target.response))

    def _experiment(self, data: dict) -> Experiment:
        return Experiment(scenario_mod.validate(data, str(self.path)))

    def data(self, values: dict[str, float]) -> dict:
        """The base scenario's tables with the free keys set (errors name the target's key)."""
        data = copy.deepcopy(self.base)
        for key, value in values.items():
            scenario_mod.assign(data, key.split("."), value, self.target_source, f"free.{key}")
        return data

    def check(self, key: str, value: float) -> None:
        """A free key that the scenario cannot take (no such key, a value it refuses) is an
        error of the target's ``free.<key>``."""
        try:
            scenario_mod.validate(self.data({key: value}), str(self.path))
        except ScenarioError as exc:
            message = str(exc).splitlines()[0].split(": ", 2)[-1]
            raise keyed(self.target_source, f"free.{key}", f"{message} (in {self.path})") from None

    def initial(self, key: str, free: Free) -> float:
        if free.initial is not None:
            return free.initial
        node = self.base
        for part in key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, (int, float)) and not isinstance(node, bool) and free.min <= node <= free.max:
            return float(node)
        return math.sqrt(free.min * free.max) if free.scale == "log" else 0.5 * (free.min + free.max)

    def predict(self, values: dict[str, float]) -> np.ndarray:
        """The model's value of every datum, in the target's order (frequencies, then damping
        ratios, per measured table; then gains, then phases [deg], per response table)."""
        data = self.data(values)
        scenario_mod.assign(data, ["simulation", "dt"], self.dt, self.target_source, "simulation.dt")
        try:
            experiment = self._experiment(data)
            rig = experiment.rig
        except ScenarioError as exc:
            problem = str(exc).splitlines()[0].split(": ", 1)[-1]
            raise keyed(self.target_source, "free", f"the scenario with {_listed(values)} is not valid: {problem} "
                        "(narrow the bounds)") from None
        out = []
        for m in self.target.measured:
            modes, bending = rig.bending_modes(m.link)
            idx = bending[np.asarray(m.modes) - 1]
            out += list(modes.hz[idx])
            if m.damping_ratios is not None:
                out += list(modes.damping_ratio[idx])
        if self.target.response:
            sys = lti.linearize(experiment, self.inputs, self.outputs)
            for k, r in enumerate(self.target.response):
                i, o = self.inputs.index(r.input), self.outputs.index(r.output)
                h = np.array([lti.response(sys, 2.0 * np.pi * f)[o, i] for f in r.frequencies_hz])
                if not np.all(np.abs(h) > 0):
                    raise keyed(self.target_source, f"response[{k}]", f"{r.input!r} does not reach {r.output!r} "
                                f"in the model with {_listed(values)} (gain 0: nothing to fit)")
                out += list(np.abs(h))
                if r.phase_deg is not None:
                    out += list(np.degrees(np.angle(h)))
        return np.array(out)


def _listed(values: dict[str, float]) -> str:
    return ", ".join(f"{k} = {v:.6g}" for k, v in values.items())


def _data_rows(target: Target) -> list[dict]:
    rows = []
    for m in target.measured:
        for mode, f, u in zip(m.modes, m.frequencies_hz, m.each("uncertainty_pct")):
            rows.append({"link": m.link, "mode": mode, "quantity": "frequency_hz", "measured": f,
                         "sigma": float(f * u / 100.0), "source": m.source})
        if m.damping_ratios is not None:
            for mode, z, u in zip(m.modes, m.damping_ratios, m.each("damping_uncertainty_pct")):
                rows.append({"link": m.link, "mode": mode, "quantity": "damping_ratio", "measured": z,
                             "sigma": float(z * u / 100.0), "source": m.source})
    for r in target.response:
        pair = {"input": r.input, "output": r.output}
        for f, g, u in zip(r.frequencies_hz, r.gain, r.each("uncertainty_pct")):
            rows.append(pair | {"frequency_hz": f, "quantity": "gain", "measured": g, "sigma": float(g * u / 100.0),
                                "source": r.source})
        if r.phase_deg is not None:
            for f, p, u in zip(r.frequencies_hz, r.phase_deg, r.each("phase_uncertainty_deg")):
                rows.append(pair | {"frequency_hz": f, "quantity": "phase_deg", "measured": p, "sigma": float(u),
                                    "source": r.source})
    return rows


def normalised_residuals(rows: list[dict], values: np.ndarray) -> np.ndarray:
    """(value - measured) / sigma of each datum; a gain's ln(value / measured) / (sigma / measured),
    a phase difference wrapped to (-180, 180] deg (module docstring)."""
    quantity = np.array([r["quantity"] for r in rows])
    measured, sigma = np.array([r["measured"] for r in rows]), np.array([r["sigma"] for r in rows])
    values = np.asarray(values, float)
    gain, phase = quantity == "gain", quantity == "phase_deg"
    diff = values - measured
    diff[phase] = 180.0 - np.mod(180.0 - diff[phase], 360.0)
    z = diff / sigma
    z[gain] = np.log(values[gain] / measured[gain]) / (sigma[gain] / measured[gain])
    return z


def from_residuals(rows: list[dict], z: np.ndarray) -> np.ndarray:
    """The values whose ``normalised_residuals`` are z (a phase: the one nearest the measured)."""
    measured, sigma = np.array([r["measured"] for r in rows]), np.array([r["sigma"] for r in rows])
    gain = np.array([r["quantity"] == "gain" for r in rows])
    return np.where(gain, measured * np.exp(z * sigma / measured), measured + z * sigma)


def label(row: dict) -> str:
    """A datum's name: ``beam mode 2 f``, ``shaker -> tip.y gain at 3.1 Hz``."""
    if "input" in row:
        return f"{row['input']} -> {row['output']} {row['quantity'].removesuffix('_deg')} at {row['frequency_hz']:.4g} Hz"
    return f"{row['link']} mode {row['mode']} " + ("f" if row["quantity"] == "frequency_hz" else "zeta")


def _uncertainty_text(row: dict) -> str:
    if row["quantity"] == "phase_deg":
        return f"{row['sigma']:.3g} deg"
    return f"{100 * row['sigma'] / row['measured']:.3g} %"


def _residual_text(row: dict) -> str:
    """The fitted model's residual: relative [%], a phase's in degrees."""
    if row["quantity"] == "phase_deg":
        return f"{row['after'] - row['measured']:+.2f} deg"
    return f"{100 * (row['after'] / row['measured'] - 1):+.2f} %"


def covariance(J: np.ndarray) -> np.ndarray:
    """(J^T J)^-1 from the singular values of J; directions with s < RCOND s_max get infinite
    variance (every parameter that has a share in them an infinite standard error)."""
    _, s, Vt = np.linalg.svd(J, full_matrices=False)
    p = J.shape[1]
    s = np.concatenate([s, np.zeros(p - len(s))])
    Vt = np.vstack([Vt, scipy.linalg.null_space(Vt).T]) if len(Vt) < p else Vt
    weak = s < RCOND * max(s.max(), np.finfo(float).tiny)
    inv = np.where(weak, 0.0, 1.0 / np.where(weak, 1.0, s) ** 2)
    cov = (Vt.T * inv) @ Vt
    blind = np.any(np.abs(Vt[weak]) > 1e-8, axis=0) if weak.any() else np.zeros(p, bool)
    cov[blind, :] = np.inf
    cov[:, blind] = np.inf
    return cov


def calibrate(scenario_path: str | Path, target_path: str | Path, target: Target | None = None) -> Fit:
    """Fit the target's free parameters of the scenario to its measured data (module docstring)."""
    target = target or load_target(target_path)
    source = str(target_path)
    model = Model(scenario_path, target, source)
    keys, frees = list(target.free), list(target.free.values())
    for key, free in zip(keys, frees):  # each key on its own, so that an error names it
        model.check(key, model.initial(key, free))
    rows = _data_rows(target)
    theta0 = np.array([f.to_theta(model.initial(k, f)) for k, f in zip(keys, frees)])
    lo = np.array([f.to_theta(f.min) for f in frees])
    hi = np.array([f.to_theta(f.max) for f in frees])
    evaluations = [0]

    def values(theta):
        return {k: f.to_value(t) for k, f, t in zip(keys, frees, theta)}

    def residuals(theta):
        evaluations[0] += 1
        return normalised_residuals(rows, model.predict(values(theta)))

    before = from_residuals(rows, residuals(theta0))
    # forward differences of 1e-4 (relative, in theta): the modes come from a finite-difference
    # linearisation whose rounding (~1e-9 relative) swamps scipy's default step (~1e-8)
    result = scipy.optimize.least_squares(residuals, np.clip(theta0, lo, hi), bounds=(lo, hi), x_scale="jac",
                                          diff_step=DIFF_STEP, xtol=1e-8, ftol=1e-10, gtol=1e-10)
    cov = covariance(result.jac)
    sd_theta = np.sqrt(np.diag(cov))
    fitted = np.array([f.to_value(t) for f, t in zip(frees, result.x)])
    stderr = np.array([v * s if f.scale == "log" else s for f, v, s in zip(frees, fitted, sd_theta)])
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = cov / np.outer(sd_theta, sd_theta)
    after = from_residuals(rows, result.fun)
    for r, b, a in zip(rows, before, after):
        r["before"], r["after"] = float(b), float(a)
    return Fit(keys=keys, values=fitted, fixed=dict(target.fixed), stderr=stderr, correlation=correlation, rows=rows,
               unidentifiable=[k for k, s, a, b in zip(keys, sd_theta, lo, hi) if not 4.0 * s <= b - a],
               at_bounds=[k for k, m in zip(keys, result.active_mask) if m != 0],
               scales=[f.scale for f in frees], bounds=[(f.min, f.max) for f in frees],
               evaluations=evaluations[0])


def _toml_key(key: str) -> str:
    bare = all(part and all(c.isalnum() or c in "_-" for c in part) for part in key.split("."))
    return key if bare else ".".join(f'"{p}"' for p in key.split("."))


def _toml_value(value: Any) -> str:
    """A fixed key's value as TOML (numbers, strings, booleans, arrays and inline tables)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
    return repr(value)


def overlay(fit: Fit, scenario_path: str | Path, target_path: str | Path, output: str | Path, name: str) -> str:
    """The calibrated scenario as an overlay of the base (``extends``, ``flexlink.scenario.read_layers``)
    whose comments record the data, the fitted values with their standard errors and
    correlations, the residuals and the warnings."""
    rel = Path(os.path.relpath(Path(scenario_path).resolve(), Path(output).resolve().parent))
    lines = [f"# Calibrated rig: {Path(scenario_path).name} fitted to {Path(target_path).name} by bounded least",
             "# squares on the model's bending modes" + (" and linearisation" if any("input" in r for r in fit.rows) else "")
             + " (flexlink.calibration). Standard errors from the Jacobian,",
             "# scaled by the data's stated uncertainty.", "#", "# data (measured +- 1 sigma: model before -> after, residual):"]
    for r, z in zip(fit.rows, fit.normalised):
        unit = {"frequency_hz": " Hz", "phase_deg": " deg"}.get(r["quantity"], "")
        lines.append(f"#   {label(r)} = {r['measured']:.6g} +- {r['sigma']:.3g}{unit}: "
                     f"{r['before']:.6g} -> {r['after']:.6g}{unit} ({_residual_text(r)}, {z:+.2f} sigma)   [{r['source']}]")
    lines += ["#", "# fitted (value +- standard error; scale; bounds):"]
    for k, v, s, scale, (a, b) in zip(fit.keys, fit.values, fit.stderr, fit.scales, fit.bounds):
        lines.append(f"#   {k} = {v:.6g} +- {s:.3g} ({scale}; [{a:g}, {b:g}])")
    if len(fit.keys) > 1:
        lines.append("# correlations:")
        for i, k in enumerate(fit.keys):
            lines.append("#   " + " ".join(f"{c:+.3f}" if np.isfinite(c) else "   n/a" for c in fit.correlation[i]) + f"  {k}")
    lines.append(f"# chi-square {float(np.sum(fit.normalised ** 2)):.4g} over {len(fit.rows)} data, {len(fit.keys)} parameters")
    for r in fit.beyond_uncertainty:
        lines.append(f"# WARNING: {label(r)}: residual {_residual_text(r)} lies beyond the data's uncertainty "
                     f"({_uncertainty_text(r)}): no parameter set within the bounds fits it")
    for k in fit.unidentifiable:
        lines.append(f"# WARNING: {k}: the data do not determine it (+-2 sigma spans more than its bounds)")
    for k in fit.at_bounds:
        lines.append(f"# WARNING: {k}: the fit stopped at its bound")
    base = scenario_mod.read_layers(Path(scenario_path)).get("description", "")
    description = f"{base} (calibrated to {Path(target_path).name})".strip()
    lines += ["", f'extends = "{rel.as_posix()}"', f'name = "{name}"', f"description = {_toml_value(description)}"]
    lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in fit.fixed.items()]
    lines += [f"{_toml_key(k)} = {float(v)!r}" for k, v in zip(fit.keys, fit.values)]
    return "\n".join(lines) + "\n"


def plot(fit: Fit, path: str | Path) -> None:
    """Measured data (+- 1 sigma) against the model before and after, relative to the data
    (phases, whose residuals are in degrees, are left to the overlay's comments)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in fit.rows if r["quantity"] != "phase_deg"]
    labels = [f"gain\n{r['frequency_hz']:.4g} Hz" if "input" in r else label(r).replace(" ", "\n", 1) for r in rows]
    x = np.arange(len(rows))
    rel = lambda key: np.array([100 * (r[key] / r["measured"] - 1) for r in rows])
    sig = np.array([100 * r["sigma"] / r["measured"] for r in rows])
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(x) + 2), 3.5))
    ax.errorbar(x, np.zeros(len(x)), yerr=sig, fmt="ks", label="measured +- 1 sigma")
    ax.plot(x, rel("before"), "o", color="0.6", label="model before")
    ax.plot(x, rel("after"), "o", color="C0", label="model calibrated")
    ax.set_xticks(x, labels)
    ax.set_xlabel("link, mode (frequency [Hz] or damping ratio [-], each relative to its measurement)")
    ax.set_ylabel("model / measured - 1 [%]")
    ax.axhline(0.0, color="0.8", lw=0.5)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120, format="png")
    plt.close(fig)

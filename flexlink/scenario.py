"""Scenario files: TOML validated into typed models.

Errors name the file and the key path, on one line:
``scenarios/x.toml: links.beam.length: Input should be greater than 0``.
No code is ever evaluated from a scenario; kinds are names. SI units throughout.
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, model_validator

from flexlink import analytic
from flexlink import validation
from flexlink.beam import Beam, Material, PointBody, Rectangle, Span, Tube
from flexlink.errors import ScenarioError, keyed
from flexlink.registry import ARMS, ACTUATORS, CONTROLLERS, SENSORS

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MaterialSpec(Strict):
    young: Positive
    density: Positive
    poisson: Annotated[float, Field(ge=0, lt=0.5)] = 0.3

    def build(self) -> Material:
        return Material(self.young, self.density, self.poisson)


class RectangleSpec(Strict):
    kind: Literal["rectangle"]
    thickness: Positive
    width: Positive

    def build(self) -> Rectangle:
        return Rectangle(self.thickness, self.width)


class TubeSpec(Strict):
    kind: Literal["tube"]
    outer_diameter: Positive
    inner_diameter: NonNegative

    @model_validator(mode="after")
    def _wall(self):
        if self.inner_diameter >= self.outer_diameter:
            raise ValueError("inner_diameter must be smaller than outer_diameter")
        return self

    def build(self) -> Tube:
        return Tube(self.outer_diameter, self.inner_diameter)


class ClampedRoot(Strict):
    kind: Literal["clamped"]

    def end(self):
        return analytic.Clamped()


class PinnedRoot(Strict):
    kind: Literal["pinned"]

    def end(self):
        return analytic.Pinned()


class HubRoot(Strict):
    """Rigid rotor turning about a fixed axis at distance ``offset`` (a_h) behind the root."""

    kind: Literal["hub"]
    inertia: NonNegative
    offset: NonNegative = 0.0
    locked: bool = False

    def end(self):
        return analytic.Hub(self.inertia, self.offset, self.locked)


class FreeTip(Strict):
    kind: Literal["free"]

    def end(self):
        return analytic.Free()


class BodyTip(Strict):
    """Rigid payload: mass m_t, centre offset a_t beyond the tip, inertia I_t about the tip."""

    kind: Literal["body"]
    mass: Positive
    offset: NonNegative = 0.0
    inertia: NonNegative = 0.0

    @model_validator(mode="after")
    def _parallel_axis(self):
        if self.inertia < self.mass * self.offset**2:
            raise ValueError("inertia about the tip must be at least mass * offset^2 (parallel-axis theorem)")
        return self

    def end(self):
        return analytic.TipBody(self.mass, self.offset, self.inertia)


class PinnedTip(Strict):
    """Tip held in place and free to turn (a revolute joint to the ground or to an arm's part,
    e.g. the moving platform of a parallel robot): a loop-closure constraint."""

    kind: Literal["pinned"]

    def end(self):
        return analytic.Pinned()


class SegmentSpec(Strict):
    """A stretch [``start``, ``end``] [m] of the link whose section differs from the link's:
    its rigidity as ``young`` [Pa] (with the link's second moment) or ``ei`` [N m^2] directly,
    its mass as ``density`` [kg/m^3] (with the link's area) or ``mass_per_length`` [kg/m];
    what is not given stays the link's. Segments do not overlap; bonded transducers add on top."""

    start: NonNegative
    end: Positive
    young: Positive | None = None
    ei: Positive | None = None
    density: Positive | None = None
    mass_per_length: Positive | None = None

    @model_validator(mode="after")
    def _given(self):
        if not self.start < self.end:
            raise ValueError(f"a segment needs start < end, got [{self.start}, {self.end}]")
        if self.young is not None and self.ei is not None:
            raise ValueError("give young or ei, not both")
        if self.density is not None and self.mass_per_length is not None:
            raise ValueError("give density or mass_per_length, not both")
        if (self.young, self.ei, self.density, self.mass_per_length) == (None,) * 4:
            raise ValueError("give young or ei, and/or density or mass_per_length")
        return self

    def span(self, beam: Beam) -> Span:
        """The segment as a change of the uniform beam's EI and mu over its stretch."""
        ei = self.ei if self.ei is not None else (
            beam.EI * self.young / beam.material.young if self.young is not None else beam.EI)
        mu = self.mass_per_length if self.mass_per_length is not None else (
            self.density * beam.section.area if self.density is not None else beam.mu)
        return Span(self.start, self.end, ei - beam.EI, mu - beam.mu)


class MassSpec(Strict):
    """A rigid body at ``x`` [m] along the link: ``mass`` [kg], its centre ``offset`` [m] from
    the centre line along the bending direction, and ``inertia`` [kg m^2] about the bending
    axis through the centre-line point (default mass * offset^2, a point mass)."""

    x: NonNegative
    mass: Positive
    inertia: NonNegative | None = None
    offset: float = 0.0

    @model_validator(mode="after")
    def _parallel_axis(self):
        if self.inertia is not None and self.inertia < self.mass * self.offset**2:
            raise ValueError("inertia about the centre line must be at least mass * offset^2 (parallel-axis theorem)")
        return self

    def body(self) -> PointBody:
        inertia = self.mass * self.offset**2 if self.inertia is None else self.inertia
        return PointBody(self.x, self.mass, inertia, self.offset)


class RootSpringSpec(Strict):
    """A compliant clamp at a clamped root: a rotational spring-damper, ``stiffness``
    [N m/rad] and ``damping`` [N m s/rad], about the bending axis at x = 0, and optionally a
    translational one across the link, ``translational_stiffness`` [N/m] and
    ``translational_damping`` [N s/m] (without it the root does not translate)."""

    stiffness: Positive
    damping: NonNegative = 0.0
    translational_stiffness: Positive | None = None
    translational_damping: NonNegative = 0.0

    @model_validator(mode="after")
    def _translational(self):
        if self.translational_stiffness is None and self.translational_damping:
            raise ValueError("translational_damping needs a translational_stiffness")
        return self


Section = Annotated[Union[RectangleSpec, TubeSpec], Field(discriminator="kind")]
Root = Annotated[Union[ClampedRoot, PinnedRoot, HubRoot], Field(discriminator="kind")]
Tip = Annotated[Union[FreeTip, BodyTip, PinnedTip], Field(discriminator="kind")]


class LinkSpec(Strict):
    length: Positive
    material: MaterialSpec
    section: Section
    plate: bool = False
    damping_ratios: list[Annotated[float, Field(ge=0, lt=1)]] = []
    discretization: Literal["chain", "flex"] = "chain"
    # flex only: the rod's vertices move in the bending plane (MuJoCo dof="2d")
    planar: bool = False
    # chain only: the clamp closure at a clamped or hub root (flexlink/links/chain.py); false:
    # uniform hinges with a half piece at each end
    clamp_closure: bool = True
    # chain only: how many modes of the clamped-pinned model problem the closure makes exact: 1
    # (the first hinge's position) or 3 (with the first two hinges' stiffness; opt-in, issue 19)
    clamp_closure_modes: Literal[1, 3] = 1
    elements: Annotated[int, Field(ge=2, le=400)] | None = None
    root: Root = ClampedRoot(kind="clamped")
    tip: Tip = FreeTip(kind="free")
    modes: Annotated[int, Field(ge=1, le=20)] = 3
    # the arm's mount body the root is placed on (``flexlink.arms``); the bench takes none
    mount: str | None = None
    # non-uniform links and compliant clamps (SegmentSpec, MassSpec, RootSpringSpec)
    segments: list[SegmentSpec] = []
    masses: list[MassSpec] = []
    root_spring: RootSpringSpec | None = None
    # chain only: C_d of the section moving face-on (a flat strip: about 1.2-2.0 by aspect ratio,
    # Hoerner 1965 ch. 3; a circular tube in cross flow: about 1.0-1.2); needs simulation.air
    drag_coefficient: Annotated[float, Field(gt=0, le=3)] | None = None

    @model_validator(mode="after")
    def _planar_flex(self):
        if self.planar and self.discretization != "flex":
            raise ValueError("planar applies to the flex discretization (the chain is planar)")
        if not self.clamp_closure and self.discretization != "chain":
            raise ValueError("clamp_closure applies to the chain discretization")
        if self.clamp_closure_modes != 1 and (self.discretization != "chain" or not self.clamp_closure):
            raise ValueError("clamp_closure_modes applies to the chain discretization with clamp_closure")
        if self.root_spring is not None and self.root.kind != "clamped":
            raise ValueError("root_spring needs a clamped root (a hub's compliance is the arm's drive_stiffness)")
        stretches = sorted((s.start, s.end) for s in self.segments)
        for (_, end), (start, _) in zip(stretches[:-1], stretches[1:]):
            if start < end:
                raise ValueError(f"segments overlap at [{start}, {end}] m")
        for what, xs in (("segments", [p for s in stretches for p in s]), ("masses", [m.x for m in self.masses])):
            if any(x > self.length for x in xs):
                raise ValueError(f"{what} must lie within the link's length {self.length} m")
        if self.drag_coefficient is not None and self.discretization != "chain":
            raise ValueError("drag_coefficient applies to the chain discretization")
        return self

    def bare_beam(self) -> Beam:
        """The uniform beam of the link's section and material."""
        return Beam(self.length, self.material.build(), self.section.build(), self.plate,
                    tuple(self.damping_ratios))

    def beam(self, added: tuple = ()) -> Beam:
        """The link's beam with its segments and masses, and the ``added`` spans and point
        bodies (what its transducers add, ``Scenario.structure``)."""
        bare = self.bare_beam()
        spans = tuple(s.span(bare) for s in self.segments) + tuple(a for a in added if isinstance(a, Span))
        bodies = tuple(m.body() for m in self.masses) + tuple(a for a in added if isinstance(a, PointBody))
        return Beam(self.length, bare.material, bare.section, self.plate, bare.damping_ratios, spans, bodies)


class AirSpec(Strict):
    """The still air around the rig (MuJoCo's fluid model, ``option.density`` and
    ``option.viscosity``): density rho [kg/m^3] and dynamic viscosity [Pa s] (air at 20 C:
    1.2, 1.8e-5). Links with a ``drag_coefficient`` feel quadratic drag and the Stokes drag of
    each piece's equivalent sphere, 6 pi viscosity r v (``flexlink.links.chain``); no other body
    feels the air (``flexlink.rig._still_air``)."""

    density: NonNegative = 1.2
    viscosity: NonNegative = 1.8e-5


class SimulationSpec(Strict):
    dt: Positive | Literal["auto"] = "auto"
    integrator: Literal["auto", "Euler", "RK4", "discrete"] = "auto"
    # Euler, chain links only (opt-in, issue 19): hinge armature dt^2 / 12 k_j, which cancels
    # semi-implicit Euler's frequency error (omega dt)^2 / 24 (flexlink.rig._correct_phase)
    phase_correction: bool = False
    duration: Positive = 1.0
    seed: Annotated[int, Field(ge=0)] = 0
    record_rate: Positive = 1000.0  # Hz, for sensors that no controller reads
    # m/s^2 in world axes; the arms move in the horizontal x-y plane. An air-bearing rig (the
    # LSM's air pads) carries the weight: gravity = [0, 0, 0] there.
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    # still air (none: vacuum, no fluid forces)
    air: AirSpec | None = None


class RecordingSpec(Strict):
    """What ``flexlink run`` records besides the full-rate series: 3D and modal frames at
    ``rate`` [Hz] (the first sample instant at or after each multiple of 1 / rate; "auto": at
    least 4x the highest reported mode, see ``flexlink.recording.frame_rate``), link
    deflections drawn ``magnification`` times larger, and the spectra of the link sensors, in dB
    (``spectrum_db``) or linear."""

    rate: Positive | Literal["auto"] = "auto"
    magnification: Positive = 20.0
    spectrum: bool = True
    spectrum_db: bool = True


PaperValue = float | list[float] | str


INSTRUMENT_SECTIONS = ("sensors", "actuators", "controllers")


class Scenario(Strict):
    name: str
    description: str = ""
    links: Annotated[dict[str, LinkSpec], Field(min_length=1)]
    simulation: SimulationSpec = SimulationSpec()
    # tables validated against their kind's Config in ``load`` (see ``flexlink.registry``);
    # no [arm] table: the bench (``flexlink.arms.bench``)
    arm: Any = None
    sensors: dict[str, Any] = {}
    actuators: dict[str, Any] = {}
    controllers: dict[str, Any] = {}
    recording: RecordingSpec = RecordingSpec()
    # figures the paper reports, keyed by metric name (``flexlink.metrics``), shown beside ours
    paper: dict[str, PaperValue] = {}
    _source: str = PrivateAttr(default="<scenario>")

    @property
    def source(self) -> str:
        return self._source

    def read_from(self, source: str, update: dict) -> Scenario:
        """A copy with ``update`` (as ``model_copy``) that names ``source`` as its file."""
        copy = self.model_copy(update=update)
        copy._source = source
        return copy

    def structure(self, name: str) -> Beam:
        """The beam of link ``name`` as built: its own segments and masses and what the
        instruments bonded to it add (each instrument config's ``added_structure``: a patch's
        mass and stiffness over its span, an accelerometer's mass; ``mass = false`` leaves it
        out)."""
        spec = self.links[name]
        bare = spec.bare_beam()
        added = tuple(item for section in (self.sensors, self.actuators) for config in section.values()
                      if getattr(config, "link", None) == name
                      for item in getattr(config, "added_structure", lambda beam: ())(bare))
        # an instrument off the link adds nothing here: its bind names the key that is wrong
        inside = tuple(a for a in added if 0.0 <= (a.start if isinstance(a, Span) else a.x)
                       and (a.end if isinstance(a, Span) else a.x) <= spec.length)
        return spec.beam(inside)


def _parse_value(text: str) -> Any:
    """A --set value is a TOML value (``40``, ``"flex"``, ``[0.01, 0.02]``); bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides: list[str], source: str) -> dict:
    """Apply ``key.path=value`` overrides. Every table on the path must exist in the file, or
    be an optional table of the schema (``simulation``, ``recording``, ...), which is then
    created; the last key is validated like any other."""
    for item in overrides:
        if "=" not in item:
            raise keyed(source, f"--set {item!r}", "expected key.path=value")
        path, text = item.split("=", 1)
        keys = path.strip().split(".")
        if not all(k.strip() for k in keys):
            raise keyed(source, f"--set {item!r}", "expected key.path=value (an empty key)")
        assign(data, keys, _parse_value(text.strip()), source, f"--set {path}")
    return data


def assign(data: dict, keys: list[str], value: Any, source: str, label: str) -> None:
    """Set the key path ``keys`` of scenario data to ``value`` as a ``--set`` does (``label``
    names it in errors)."""
    node, schema = data, Scenario
    for depth, key in enumerate(keys[:-1]):
        if isinstance(node, list):  # an array's item by its index (``masses.0.mass``)
            if not (key.isdigit() and int(key) < len(node)):
                raise keyed(source, label, f"{'.'.join(keys[:depth])!r} has no item {key!r} ({len(node)} items, from 0)")
            node, schema = node[int(key)], None
            continue
        table = _field_table(schema, key)
        if isinstance(node, dict) and key not in node and isinstance(table, type) and not isinstance(schema, tuple):
            node[key] = {}
        elif isinstance(node, dict) and key not in node and isinstance(_field_default(schema, key), (list, tuple)):
            node[key] = list(_field_default(schema, key))  # an item of a default array (``simulation.gravity.0``)
        if not isinstance(node, dict) or key not in node:
            raise keyed(source, label, f"no key {'.'.join(keys[: depth + 1])!r}")
        node, schema = node[key], table
    if isinstance(node, list):
        if not (keys[-1].isdigit() and int(keys[-1]) < len(node)):
            raise keyed(source, label, f"{'.'.join(keys[:-1])!r} has no item {keys[-1]!r} ({len(node)} items, from 0)")
        node[int(keys[-1])] = value
    elif not isinstance(node, dict):
        raise keyed(source, label, f"{'.'.join(keys[:-1])!r} is not a table")
    else:
        node[keys[-1]] = value


def _field_table(schema: Any, key: str) -> Any:
    """The schema of the table at ``key`` under ``schema``: a model class (an optional table,
    ``AirSpec`` of ``AirSpec | None``, which a key path may create), a tuple (model,) for the
    tables of a mapping (``links``: each a ``LinkSpec``, not created), else None."""
    if isinstance(schema, tuple):
        return schema[0]
    field = schema.model_fields.get(key) if isinstance(schema, type) else None
    annotation = field.annotation if field is not None else None
    if get_origin(annotation) is dict:
        value = get_args(annotation)[1]
        return (value,) if isinstance(value, type) and issubclass(value, BaseModel) else None
    if isinstance(annotation, type):
        return annotation if issubclass(annotation, BaseModel) else None
    tables = [a for a in get_args(annotation) if isinstance(a, type) and issubclass(a, BaseModel)]
    return tables[0] if len(tables) == 1 else None


def _field_default(schema: Any, key: str) -> Any:
    """The default of field ``key`` of the model class ``schema`` (None if there is none)."""
    field = schema.model_fields.get(key) if isinstance(schema, type) and issubclass(schema, BaseModel) else None
    return None if field is None else field.default


def leaves(data: dict, prefix: tuple = ()) -> list[tuple[list[str], Any]]:
    """(key path, value) of every value of nested tables that is not a table itself."""
    out = []
    for key, value in data.items():
        if isinstance(value, dict) and value:
            out += leaves(value, prefix + (key,))
        else:
            out.append((list(prefix + (key,)), value))
    return out


def read_layers(path: Path, seen: tuple = ()) -> dict:
    """The data of a scenario file. A file with ``extends = "base.toml"`` (relative to it) is an
    overlay: the base's data with each of the overlay's keys set as a ``--set`` would (a
    calibrated rig, ``flexlink calibrate``)."""
    data = read_toml(path, "scenario")
    base = data.pop("extends", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise keyed(str(path), "extends", "must be the path of a scenario file")
    base_path = (path.parent / base).resolve()
    if base_path in seen:
        raise keyed(str(path), "extends", f"{base!r} extends this file again (a cycle)")
    merged = read_layers(base_path, seen + (path.resolve(),))
    for keys, value in leaves(data):
        assign(merged, keys, value, str(path), ".".join(keys))
    return merged


MAX_FILE_BYTES = 4_000_000  # a file of tables, not of data: TOML parses about 5 MB/s


def read_toml(path: Path, what: str) -> dict:
    """The tables of the TOML file ``path`` (a ``what``: scenario, reproduction); a missing or
    broken file is a one-line error naming it."""
    if not path.is_file():
        raise ScenarioError(f"{path}: no such {what} file")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError(f"{path}: {size / 1e6:.3g} MB, beyond the {MAX_FILE_BYTES / 1e6:g} MB a {what} file "
                                "may have (the shipped ones are under 25 kB)")
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start})") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: invalid TOML: {exc}") from None


def load(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """The validated scenario of a TOML file (an overlay: ``read_layers``) with ``--set`` style
    overrides. Every problem of the file is reported at once, one ``file: key: message`` line each (``flexlink.validation``)."""
    path = Path(path)
    source = str(path)
    return validate(apply_overrides(read_layers(path), overrides or [], source), source)


def revised(scenario: Scenario, overrides: Sequence[str] = (), **tables: Any) -> Scenario:
    """``scenario`` with whole top-level ``tables`` replaced (e.g. ``controllers``) and then
    ``key.path=value`` overrides, validated as ``load`` validates a file: the variant of a rig
    that a design builds beside it (a perturbed load, an identification run)."""
    data = {**scenario.model_dump(exclude_unset=True), **tables}
    return validate(apply_overrides(data, list(overrides), scenario.source), scenario.source)


def validate(data: dict, source: str) -> Scenario:
    """The validated scenario of the tables ``data`` of the file ``source``, every problem at
    once (``load``)."""
    problems = validation.number_problems(source, data)
    scenario = None
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        problems += validation.validation_problems(source, data, exc)
    if scenario is not None and scenario.simulation.air is None:
        problems += [str(keyed(source, f"links.{name}.drag_coefficient", "needs simulation.air (the air's density)"))
                     for name, link in scenario.links.items() if link.drag_coefficient is not None]
    configs = {section: {name: _kind_config(REGISTRIES[section], table, (section, name), data, source, problems)
                         for name, table in (data.get(section) or {}).items()}
               for section in INSTRUMENT_SECTIONS if isinstance(data.get(section, {}), dict)}
    configs["arm"] = _kind_config(ARMS, data.get("arm", {"kind": "bench"}), ("arm",), data, source, problems)
    if problems:
        problems.sort(key=lambda line: ": unknown key" not in line)  # above what the value would break
        raise ScenarioError("\n".join(_unique_keys(problems)))
    return scenario.read_from(source, configs)


REGISTRIES = {"sensors": SENSORS, "actuators": ACTUATORS, "controllers": CONTROLLERS}


def _unique_keys(problems: list[str]) -> list[str]:
    """The first problem of each ``file: key`` (a non-finite number before the bound it fails)."""
    seen, out = set(), []
    for line in problems:
        key = line.split(": ", 2)[:2]
        if tuple(key) not in seen:
            seen.add(tuple(key))
            out.append(line)
    return out


def _kind_config(registry, table: Any, key: tuple, data: dict, source: str, problems: list[str]):
    """A table validated against the Config of the kind it names (None if it is not valid: its
    problems are appended to ``problems``)."""
    path = ".".join(key)
    if not isinstance(table, dict) or "kind" not in table:
        problems.append(str(keyed(source, f"{path}.kind", "a kind is required")))
        return None
    try:
        cls = registry.get(table["kind"])
    except (KeyError, TypeError) as exc:
        problems.append(str(keyed(source, f"{path}.kind", exc.args[0] if isinstance(exc, KeyError) else "must be a name")))
        return None
    try:
        return cls.Config.model_validate(table)
    except ValidationError as exc:
        problems += validation.validation_problems(source, data, exc, key)
        return None

"""Scenario files: TOML validated into typed models.

Errors name the file and the key path, on one line:
``scenarios/x.toml: links.beam.length: Input should be greater than 0``.
No code is ever evaluated from a scenario; kinds are names. SI units throughout.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, model_validator

from flexlink import analytic
from flexlink.beam import Beam, Material, Rectangle, Tube

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class ScenarioError(Exception):
    """A scenario that cannot be used; the message is one line naming file and key."""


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


Section = Annotated[Union[RectangleSpec, TubeSpec], Field(discriminator="kind")]
Root = Annotated[Union[ClampedRoot, PinnedRoot, HubRoot], Field(discriminator="kind")]
Tip = Annotated[Union[FreeTip, BodyTip], Field(discriminator="kind")]


class LinkSpec(Strict):
    length: Positive
    material: MaterialSpec
    section: Section
    plate: bool = False
    damping_ratios: list[Annotated[float, Field(ge=0, lt=1)]] = []
    discretization: Literal["chain", "flex"] = "chain"
    elements: Annotated[int, Field(ge=2, le=400)] | None = None
    root: Root = ClampedRoot(kind="clamped")
    tip: Tip = FreeTip(kind="free")
    modes: Annotated[int, Field(ge=1, le=20)] = 3

    def beam(self) -> Beam:
        return Beam(self.length, self.material.build(), self.section.build(), self.plate,
                    tuple(self.damping_ratios))


class SimulationSpec(Strict):
    dt: Positive | Literal["auto"] = "auto"
    integrator: Literal["auto", "Euler", "RK4", "discrete"] = "auto"
    duration: Positive = 1.0
    seed: Annotated[int, Field(ge=0)] = 0
    record_rate: Positive = 1000.0  # Hz, for sensors that no controller reads


INSTRUMENT_SECTIONS = ("sensors", "actuators", "controllers")


class Scenario(Strict):
    name: str
    description: str = ""
    links: Annotated[dict[str, LinkSpec], Field(min_length=1)]
    simulation: SimulationSpec = SimulationSpec()
    # tables validated against their kind's Config in ``load`` (see ``flexlink.registry``)
    sensors: dict[str, Any] = {}
    actuators: dict[str, Any] = {}
    controllers: dict[str, Any] = {}
    _source: str = PrivateAttr(default="<scenario>")

    @property
    def source(self) -> str:
        return self._source


def _key_path(data: Any, loc: tuple) -> str:
    """Dotted key path of a pydantic error location (``links.beam.section.width``), written
    against the input: the tags pydantic adds for tagged unions are skipped."""
    parts: list[str] = []
    node = data
    for item in loc:
        if isinstance(node, list) and isinstance(item, int):
            parts[-1] += f"[{item}]"
            node = node[item] if item < len(node) else None
        elif isinstance(node, dict) and item in node:
            parts.append(str(item))
            node = node[item]
        elif isinstance(node, dict) and item != node.get("kind"):
            parts.append(str(item))  # a missing or unknown key
            node = None
    return ".".join(parts) or "(top level)"


def _parse_value(text: str) -> Any:
    """A --set value is a TOML value (``40``, ``"flex"``, ``[0.01, 0.02]``); bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides: list[str], source: str) -> dict:
    """Apply ``key.path=value`` overrides; the path must already exist, except a last key that
    the schema may accept (it is then validated like any other key)."""
    for item in overrides:
        if "=" not in item:
            raise ScenarioError(f"{source}: --set {item!r}: expected key.path=value")
        path, text = item.split("=", 1)
        keys = path.strip().split(".")
        node = data
        for depth, key in enumerate(keys[:-1]):
            if not isinstance(node, dict) or key not in node:
                raise ScenarioError(f"{source}: --set {path}: no key {'.'.join(keys[: depth + 1])!r}")
            node = node[key]
        if not isinstance(node, dict):
            raise ScenarioError(f"{source}: --set {path}: {'.'.join(keys[:-1])!r} is not a table")
        node[keys[-1]] = _parse_value(text.strip())
    return data


def load(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise ScenarioError(f"{source}: no such scenario file")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: invalid TOML: {exc}") from None
    data = apply_overrides(data, overrides or [], source)
    try:
        scenario = Scenario.model_validate(data)
        configs = {section: _instrument_configs(data, section, source) for section in INSTRUMENT_SECTIONS}
    except ValidationError as exc:
        raise ScenarioError(_validation_message(source, data, exc)) from None
    scenario = scenario.model_copy(update=configs)
    scenario._source = source
    return scenario


def _validation_message(source: str, data: Any, exc: ValidationError, prefix: tuple = ()) -> str:
    err = exc.errors()[0]
    more = f" (+{exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
    msg = err["msg"].removeprefix("Value error, ")
    return f"{source}: {_key_path(data, prefix + tuple(err['loc']))}: {msg}{more}"


def _instrument_configs(data: dict, section: str, source: str) -> dict:
    """Validate each ``[section.NAME]`` table against the Config of its ``kind``."""
    from flexlink import controllers, instruments  # noqa: F401  (register the built-in kinds)
    from flexlink.registry import ACTUATORS, CONTROLLERS, SENSORS

    registry = {"sensors": SENSORS, "actuators": ACTUATORS, "controllers": CONTROLLERS}[section]
    out = {}
    for name, table in data.get(section, {}).items():
        if not isinstance(table, dict) or "kind" not in table:
            raise ScenarioError(f"{source}: {section}.{name}.kind: a kind is required")
        try:
            cls = registry.get(table["kind"])
        except KeyError as exc:
            raise ScenarioError(f"{source}: {section}.{name}.kind: {exc.args[0]}") from None
        try:
            out[name] = cls.Config.model_validate(table)
        except ValidationError as exc:
            raise ScenarioError(_validation_message(source, data, exc, (section, name))) from None
    return out

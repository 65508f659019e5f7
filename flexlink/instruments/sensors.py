"""Built-in sensor kinds. Each returns the transducer's output; the electrical chain
(``electrical = {...}`` in the scenario) turns it into what the ADC delivers.

Joint kinds read named joints. Link kinds read the structure only through the link interface
(deflection, slope and curvature in the root frame, probe sites placed by ``Link.attach_probe``);
their positions x are material coordinates along the link, 0 <= x <= L. The links bend in the
horizontal x-y plane with gravity along -z (``flexlink.rig``), so no in-plane reading sees
gravity.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Annotated, ClassVar, Literal

import mujoco
import numpy as np
from pydantic import Field, model_validator

from flexlink import analytic
from flexlink.link_modes import analytic_modes
from flexlink.beam import PointBody, Rectangle
from flexlink.instruments import piezo
from flexlink.instruments.base import InstrumentError, PiezoLayerConfig, PiezoPreset, Sensor, SensorConfig

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class JointConfig(SensorConfig):
    kind: Literal["joint"] = "joint"
    joint: str
    quantity: Literal["position", "velocity"] = "position"


class JointSensor(Sensor):
    """Position [rad or m] or velocity of any hinge or slide joint (hub, slider)."""

    Config = JointConfig

    def bind(self, rig):
        joint = self.joint_of(rig, self.config.joint)
        self._adr = int(joint.qposadr[0] if self.config.quantity == "position" else joint.dofadr[0])
        self._array = "qpos" if self.config.quantity == "position" else "qvel"
        self._unit = self.joint_unit(rig, self.config.joint) + ("" if self.config.quantity == "position" else "/s")

    def unit(self):
        return self._unit

    def reader(self, data):
        values, adr = memoryview(getattr(data, self._array)), self._adr  # floats, faster than numpy's item
        return lambda: values[adr]


class EncoderConfig(SensorConfig):
    kind: Literal["encoder"] = "encoder"
    joint: str
    resolution_deg: Positive = 0.072  # least count; the hub-angle paper: 5000 counts/rev


class Encoder(Sensor):
    """Incremental encoder: the joint angle truncated to whole counts (rad)."""

    Config = EncoderConfig

    def bind(self, rig):
        self._adr = int(self.joint_of(rig, self.config.joint).qposadr[0])
        self._count = math.radians(self.config.resolution_deg)
        self._unit = self.joint_unit(rig, self.config.joint)

    def unit(self):
        return self._unit

    def reader(self, data):
        qpos, adr, count, floor = memoryview(data.qpos), self._adr, self._count, math.floor
        return lambda: floor(qpos[adr] / count + 1e-9) * count

    def measure_linear(self, data):
        return data.qpos[self._adr]


class TachometerConfig(SensorConfig):
    kind: Literal["tachometer"] = "tachometer"
    joint: str
    gain: float = 1.0  # V per rad/s


class Tachometer(Sensor):
    """Tachogenerator: V = gain * joint rate."""

    Config = TachometerConfig

    def bind(self, rig):
        self._adr = int(self.joint_of(rig, self.config.joint).dofadr[0])
        self._unit = self.gain_unit("gain", self.joint_unit(rig, self.config.joint) + "/s")

    def unit(self):
        return self._unit

    def reader(self, data):
        qvel, adr, gain = memoryview(data.qvel), self._adr, self.config.gain
        return lambda: gain * qvel[adr]




# ---- sensors on a link ------------------------------------------------------------------
class LinkSensorConfig(SensorConfig):
    link: str


class LinkSensor(Sensor):
    """A sensor on one link; ``positions`` names the config keys holding material x [m]."""

    Config = LinkSensorConfig
    positions: ClassVar[tuple[str, ...]] = ()

    def _resolve(self, rig) -> None:
        self.link = self.link_of(rig, self.config.link)
        for key in self.positions:
            if getattr(self.config, key) is not None:
                self.check_on_link(self.link, key, getattr(self.config, key))

    def bind(self, rig):
        self._resolve(rig)


class StrainGaugeConfig(LinkSensorConfig):
    """Gauge bridge at ``x``: either ``K_s`` [V m] directly, or ``gauge_factor``,
    ``excitation_v`` [V], ``amplifier_gain`` and ``bridge`` ("quarter", "half", "full")."""

    kind: Literal["strain_gauge"] = "strain_gauge"
    x: NonNegative
    K_s: float | None = None
    gauge_factor: Positive | None = None
    excitation_v: Positive | None = None
    amplifier_gain: Positive = 1.0
    bridge: Literal["quarter", "half", "full"] = "quarter"

    @model_validator(mode="after")
    def _one_gain(self):
        bridge = sorted({"gauge_factor", "excitation_v", "amplifier_gain", "bridge"} & self.model_fields_set)
        if self.K_s is not None and bridge:
            raise ValueError(f"give K_s or the bridge ({', '.join(bridge)}), not both")
        if self.K_s is None and (self.gauge_factor is None or self.excitation_v is None):
            raise ValueError("give K_s, or gauge_factor and excitation_v")
        return self


class StrainGauge(LinkSensor):
    """V = K_s w''(x) (Mohamed 2005 eq. 1); K_s from the bridge by ``piezo.strain_gauge_gain`` with
    the gauges on the section's surfaces (half depth)."""

    Config = StrainGaugeConfig
    positions = ("x",)

    def bind(self, rig):
        super().bind(rig)
        c = self.config
        self._curvature = self.link.curvature_operator([c.x])
        self._gain = c.K_s if c.K_s is not None else piezo.strain_gauge_gain(
            c.gauge_factor, c.excitation_v, c.amplifier_gain, self.link.beam.section.half_depth, c.bridge)

    def measure(self, data):
        return self._gain * self._curvature(data)[0]

    def unit(self):
        return "V"

    def linear_readout(self):
        linear = self.link.curvature_matrix([self.config.x])
        return None if linear is None else (np.array([self._gain]), *linear)


GAUSS_ORDER = 6  # Gauss–Legendre points per half element


class PiezoSensorConfig(LinkSensorConfig, PiezoLayerConfig):
    """A piezo layer (``PiezoLayerConfig``) bonded to one face of the link, read by a voltage
    follower. ``face`` is the
    surface ("+y" or "-y", y the bending direction); ``z`` [m], the distance from the neutral
    axis to the layer's mid-plane (the LSM paper's eq. 1), defaults to the section's half depth plus
    half the layer thickness (bond line neglected). The layer's ``capacitance`` [F] and the
    follower's ``input_capacitance`` [F] add up to C; an ``input_resistance`` R [ohm] makes the
    follower input a first-order high pass with corner 1 / (2 pi R C) (the LSM paper, "Modal Sensor
    Output Gains"), realised as the electrical chain's ``highpass_hz``, which may then not be
    given as well (the chain has one high-pass stage).
    """

    face: Literal["+y", "-y"] = "+y"
    z: Positive | None = None
    capacitance: Positive
    input_capacitance: NonNegative = 0.0
    input_resistance: Positive | None = None

    @property
    def total_capacitance(self) -> float:
        return self.capacitance + self.input_capacitance

    def signed_z(self, beam) -> float:
        """Distance of the layer's mid-plane from the neutral axis, negative on the -y face."""
        z = self.z if self.z is not None else beam.section.half_depth + self.layer().thickness / 2.0
        return -z if self.face == "-y" else z


class PiezoSensor(LinkSensor):
    """An electrode of signed width b(x) over [x1, x2]: charge Q = -z e31 int b(x) w''(x) dx
    (the LSM paper's eq. 1; for constant b it is -z e31 b (w'(x2) - w'(x1)), ``piezo.patch_sensor_charge``),
    output V = Q / C (voltage follower). The integral uses the link's curvature at Gauss–Legendre
    points on panels of half an element, set up at bind; the chain's curvature is linear on each
    element, the flex link's between vertices, so on every panel. (The chain's slope is piecewise
    constant: a slope difference would see only the hinges inside a patch.)"""

    Config = PiezoSensorConfig

    def span(self) -> tuple[float, float]:
        raise NotImplementedError

    def width(self, rig, x: np.ndarray) -> np.ndarray:
        """Signed electrode width b [m] at the material points x."""
        raise NotImplementedError

    def _panels(self, x1: float, x2: float) -> np.ndarray:
        breaks = self.link.panel_breaks()
        inner = breaks[(breaks > x1) & (breaks < x2)]
        return np.unique(np.concatenate([[x1], inner, [x2]]))

    def bind(self, rig):
        super().bind(rig)
        c = self.config
        if c.input_resistance is not None and c.electrical.highpass_hz is not None:
            raise InstrumentError("electrical.highpass_hz", "input_resistance already sets the high-pass "
                                  "corner 1 / (2 pi R C); give one of them")
        edges = self._panels(*self.span())
        t, w = np.polynomial.legendre.leggauss(GAUSS_ORDER)
        half = np.diff(edges)[:, None] / 2.0
        x = (edges[:-1, None] + half * (t + 1.0)).ravel()
        self._curvature = self.link.curvature_operator(x)
        z = c.signed_z(self.link.beam)  # the -y face stretches where the +y face shortens
        b = self.width(rig, x)
        self._weights = -z * c.layer().e31 * (half * w).ravel() * b / c.total_capacitance

    def measure(self, data):
        return self._weights @ self._curvature(data)

    def unit(self):
        return "V"

    def chain_config(self):
        c = self.config
        if c.input_resistance is None:
            return c.electrical
        corner = piezo.follower_corner_hz(c.input_resistance, c.total_capacitance)
        return c.electrical.model_copy(update={"highpass_hz": corner})


def _face_width(link) -> float | None:
    """Width of the flat bonding face of a rectangular section (None for a tube)."""
    section = link.beam.section
    return section.width if isinstance(section, Rectangle) else None


class PztPatchConfig(PiezoSensorConfig):
    """Rectangular patch over [``x1``, ``x2``] [m], ``width`` [m] across the face (the 3-PRR paper
    section 6: BM532 sensors 6.35 x 6.35 x 0.254 mm), adding its mass and stiffness there."""

    kind: Literal["pzt_patch"] = "pzt_patch"

    def added_structure(self, beam):
        return self.layer_span(beam, self.x1, self.x2, self.width, 1)
    x1: NonNegative
    x2: NonNegative
    width: Positive

    @model_validator(mode="after")
    def _ordered(self):
        if not self.x1 < self.x2:
            raise ValueError(f"the patch needs x1 < x2, got [{self.x1}, {self.x2}]")
        return self


class PztPatch(PiezoSensor):
    """PZT or MFC patch used as a sensor: constant electrode width."""

    Config = PztPatchConfig
    positions = ("x1", "x2")

    def span(self):
        return self.config.x1, self.config.x2

    def width(self, rig, x):
        face = _face_width(self.link)
        if face is not None and self.config.width > face:
            raise InstrumentError("width", f"{self.config.width} m is wider than link {self.link.name!r} ({face} m)")
        return np.full_like(x, self.config.width)


class PvdfModalConfig(PiezoSensorConfig):
    """Film over the whole link. ``width_profile = "modal"``: electrode width proportional to the
    curvature phi_i'' of analytic mode ``mode`` = i of the link (its scenario root and tip),
    film flipped where phi_i'' changes sign; ``"uniform"``: constant width. ``width_fraction``
    is the largest |b| as a share of the face width (the LSM paper: 1.0 full, 0.5 half width)."""

    kind: Literal["pvdf_modal"] = "pvdf_modal"
    material: PiezoPreset | None = "PVDF"
    width_profile: Literal["modal", "uniform"] = "modal"
    mode: Annotated[int, Field(ge=1, le=20)] | None = None
    width_fraction: Annotated[float, Field(gt=0, le=1)] = 1.0

    @model_validator(mode="after")
    def _mode_given(self):
        if (self.mode is None) == (self.width_profile == "modal"):
            raise ValueError("a modal film needs a mode; a uniform one takes none")
        return self

    def added_structure(self, beam):
        """The film as a uniform strip of the largest electrode width over the whole link (the
        film is cut from such a strip; where it is cut to the electrode's shape this is an upper
        bound). A tube has no flat face for it: nothing is added."""
        if not isinstance(beam.section, Rectangle):
            return ()
        return self.layer_span(beam, 0.0, beam.length, self.width_fraction * beam.section.width, 1)


class PvdfModal(PiezoSensor):
    """Shaped PVDF modal sensor (the LSM paper's eqs. 1-3): with b proportional to phi_i'', the
    secondary orthogonality int phi_i'' phi_j'' dx = 0 (i != j) makes V proportional to the
    modal coordinate q_i. The polarity is that of the mode with phi_i(L) > 0
    (``flexlink.analytic``)."""

    Config = PvdfModalConfig

    def span(self):
        return 0.0, self.link.beam.length

    def width(self, rig, x):
        face = _face_width(self.link)
        if face is None:
            raise InstrumentError("link", f"link {self.link.name!r}: a shaped film needs a rectangular section")
        c = self.config
        if c.width_profile == "uniform":
            return np.full_like(x, c.width_fraction * face)
        spec = rig.scenario.links[self.link.name]
        shape = analytic.modes(self.link.beam, spec.root.end(), spec.tip.end(), c.mode)
        # normalised over the quadrature points and panel edges (ends included)
        grid = np.concatenate([x, self._panels(*self.span())])
        return piezo.modal_electrode_width(shape.ddphi(grid)[c.mode - 1], c.width_fraction * face)[: len(x)]


# A miniature piezoelectric accelerometer's mass, 0.5 g (PCB Piezotronics 352C22 datasheet:
# 0.5 gm): assumed where a scenario gives none (Mohamed 2005 names no type).
ACCELEROMETER_MASS = 0.5e-3


class AccelerometerConfig(LinkSensorConfig):
    """At ``x`` [m] (default: the tip), along ``axes`` of the link's local frame there ("y"
    transverse, "x" along the centre line; channels ``<name>.y``, ``<name>.x``), with gain
    ``K_a`` [V per m/s^2] (Mohamed 2005 eq. 2)."""

    kind: Literal["accelerometer"] = "accelerometer"
    x: NonNegative | None = None
    axes: Annotated[list[Literal["x", "y"]], Field(min_length=1, max_length=2)] = ["y"]
    K_a: float = 1.0
    # its mass [kg] as a point mass at x: true = ACCELEROMETER_MASS, false = none
    mass: bool | Positive = True

    def added_structure(self, beam):
        if self.mass is False:
            return ()
        mass = ACCELEROMETER_MASS if self.mass is True else float(self.mass)
        return (PointBody(beam.length if self.x is None else self.x, mass),)

    @model_validator(mode="after")
    def _distinct(self):
        if len(set(self.axes)) != len(self.axes):
            raise ValueError(f"axes must be distinct, got {self.axes}")
        return self


class Accelerometer(LinkSensor):
    """Acceleration of the material point at x in the link's local frame there, hub and
    rigid-body motion included: transversally V = K_a (theta_tt (r + x) + w_tt) (Mohamed 2005
    eq. 2), axially the centripetal part too. MuJoCo's native accelerometers on the link's
    probe sites at x, weighted; a site frame that stays parallel to the root frame (flex
    vertices) is turned by the local slope w'(x). The z axes stay vertical, so gravity shows on
    neither axis."""

    Config = AccelerometerConfig
    positions = ("x",)

    def __init__(self, name, config):
        super().__init__(name, config)
        self.channels = tuple(config.axes)

    def attach(self, rig):
        self._resolve(rig)
        self._x = self.link.beam.length if self.config.x is None else self.config.x
        try:
            self._probes = self.link.attach_probe(rig.spec, self._x, f"{self.name}_accelerometer")
        except NotImplementedError as exc:
            raise InstrumentError("link", str(exc)) from None
        for probe in self._probes:
            rig.spec.add_sensor(name=probe.site, type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
                                objtype=mujoco.mjtObj.mjOBJ_SITE, objname=probe.site)

    def bind(self, rig):
        super().bind(rig)
        self._adr = [rig.model.sensor(p.site).adr[0] for p in self._probes]
        self._axes = np.array(["xy".index(a) for a in self.config.axes])
        # probes that all turn with the link: a weighted sum of sensordata entries
        self._turning = all(p.turns for p in self._probes)
        self._index = np.array([[adr + a for a in self._axes] for adr in self._adr])
        self._weights = self.config.K_a * np.array([p.weight for p in self._probes])

    def unit(self):
        return self.gain_unit("K_a", "m/s^2")

    def reader(self, data):
        if self._turning and self._index.size == 1:  # one probe, one axis (a chain link): one product
            values, adr, weight = memoryview(data.sensordata), int(self._index[0, 0]), float(self._weights[0])
            return lambda: weight * values[adr]
        return partial(self._measure, data)

    def _measure(self, data):
        if self._turning:
            acc = self._weights @ data.sensordata[self._index]
            return acc if len(acc) > 1 else float(acc[0])
        acc = np.zeros(2)
        slope = None
        for probe, adr in zip(self._probes, self._adr):
            a = data.sensordata[adr : adr + 2]
            if not probe.turns:
                if slope is None:
                    slope = float(self.link.slope(data, self._x)[0])
                c, s = math.cos(slope), math.sin(slope)
                a = np.array([c * a[0] + s * a[1], -s * a[0] + c * a[1]])
            acc += probe.weight * a
        acc = self.config.K_a * acc[self._axes]
        return acc if len(acc) > 1 else float(acc[0])


class TipPositionConfig(LinkSensorConfig):
    kind: Literal["tip_position"] = "tip_position"
    gain: float = 1.0  # V per m


class TipPosition(LinkSensor):
    """Optical tip sensor (the hub-angle paper's section II: an LED on the hub and a position-sensitive
    detector): V = gain w(L), the tip's deflection from the hub line (the root frame's x axis)."""

    Config = TipPositionConfig

    def bind(self, rig):
        super().bind(rig)
        self._x = np.array([self.link.beam.length])

    def measure(self, data):
        return self.config.gain * self.link.deflection(data, self._x)[0]

    def unit(self):
        return self.gain_unit("gain", "m")


class ModalCoordinateConfig(LinkSensorConfig):
    """Modal coordinate q_i of analytic mode ``mode`` = i of the link, times ``gain``."""

    kind: Literal["modal_coordinate"] = "modal_coordinate"
    mode: Annotated[int, Field(ge=1, le=20)]
    gain: float = 1.0


class ModalCoordinate(LinkSensor):
    """The true modal coordinate q_i = <phi_i, w> [sqrt(kg) m] of the link's deflection on its
    mass-normalised analytic mode i (the modes ``flexlink modes`` compares with, the recording's
    ``/links/<name>/modal/q<i>``), by ``flexlink.links.base.modal_projection``: a reference to
    measure modal filters and modal controllers against, not a transducer."""

    Config = ModalCoordinateConfig

    def bind(self, rig):
        super().bind(rig)
        modes = analytic_modes(rig, self.link.name, self.config.mode)
        project = self.link.modal_operator(modes)
        i = self.config.mode - 1
        self._q = lambda data: project(data)[i]

    def measure(self, data):
        return self.config.gain * self._q(data)

    def unit(self):
        """The modal coordinate's own unit; "" once a ``gain`` scales it."""
        return "" if "gain" in self.config.model_fields_set else "sqrt(kg) m"


__all__ = ["JointSensor", "Encoder", "Tachometer", "StrainGauge", "PztPatch", "PvdfModal", "Accelerometer",
           "TipPosition", "ModalCoordinate"]

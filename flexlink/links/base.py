"""Layer 2: the link interface shared by every discretization.

A link is built inside a *root body* (``<name>_root``) that the arm places at a mount frame.
The link's undeformed centre line runs along the root body's x axis from x = 0 to x = L, and
it bends in the root body's x–y plane. Everything above this layer (instruments, modal
projections, viewers) talks to a link only through the methods below: they never look at
joints or vertices directly.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from flexlink.beam import Beam


@dataclass(frozen=True)
class Probe:
    """A site that carries ``weight`` of a material point. ``turns``: its frame turns with the
    link's local frame at the point (else it stays parallel to the root frame)."""

    site: str
    weight: float
    turns: bool


class Link(ABC):
    """A flexible link: a beam discretized into MuJoCo structure."""

    discretization: str = ""
    default_elements: int = 20

    def __init__(self, name: str, beam: Beam, elements: int | None = None, root_spring=None):
        self.name = name
        self.beam = beam
        self.elements = int(elements or self.default_elements)
        if self.elements < 2:
            raise ValueError(f"link {name!r}: elements must be >= 2")
        # a compliant clamp (scenario ``RootSpringSpec``): joints of the root body, the link's own
        self.root_spring = root_spring
        self.model: mujoco.MjModel | None = None
        self.root_id = -1

    @classmethod
    def from_spec(cls, name: str, spec, beam: Beam | None = None) -> Link:
        """The link a scenario's ``LinkSpec`` describes; ``beam``: the link's beam as built
        (``Scenario.structure``: transducers included), else the spec's own."""
        return cls(name, beam or spec.beam(), spec.elements, spec.root_spring)

    @property
    def element_length(self) -> float:
        return self.beam.length / self.elements

    @property
    def root_body(self) -> str:
        return f"{self.name}_root"

    # ---- building -------------------------------------------------------------------------
    def root_spring_joints(self) -> list[str]:
        """Names of the compliant clamp's joints in the root body: a slide across the link (y),
        when translational, then a hinge about the bending axis (z), both at x = 0."""
        if self.root_spring is None:
            return []
        slide = [f"{self.name}_root_slide"] if self.root_spring.translational_stiffness is not None else []
        return slide + [f"{self.name}_root_hinge"]

    def add_root_spring(self, root: mujoco.MjsBody) -> None:
        """The compliant clamp's spring-dampers as joints of the root body (joint stiffness
        and damping: k theta and c theta_t about x = 0, k_t y and c_t y_t across the link)."""
        spring = self.root_spring
        if spring is None:
            return
        if spring.translational_stiffness is not None:
            add_joint(root, f"{self.name}_root_slide", mujoco.mjtJoint.mjJNT_SLIDE, (0, 1, 0),
                      spring.translational_stiffness, spring.translational_damping)
        add_joint(root, f"{self.name}_root_hinge", mujoco.mjtJoint.mjJNT_HINGE, (0, 0, 1), spring.stiffness,
                  spring.damping)

    def root_spring_dofs(self, model: mujoco.MjModel) -> np.ndarray:
        return np.array([model.joint(j).dofadr[0] for j in self.root_spring_joints()], dtype=int)

    @abstractmethod
    def build(self, spec: mujoco.MjSpec, mount: mujoco.MjsBody, pos=(0.0, 0.0, 0.0), payload=None) -> None:
        """Add the body ``<name>_root`` holding the link to the ``mount`` body of ``spec``, its
        root at ``pos`` in the mount's frame; ``payload`` (mass m_t, centre offset a_t, inertia
        I_t about the tip) rigidly attached at x = L, or None."""

    def flexcomp(self) -> str | None:
        """MJCF of the link that MjSpec cannot make, which ``flexlink.rig`` puts into the root
        body (a flex rod's ``<flexcomp>``); None: none."""
        return None

    def attach_probe(self, spec: mujoco.MjSpec, x: float, name: str) -> list[Probe]:
        """Add sites (named ``<name>_<k>``) that follow the material point at x; its motion is
        the weighted sum of theirs (accelerometers, point forces)."""
        raise NotImplementedError(f"{self.discretization} links do not support probes")

    def set_stiffness_damping(self, spec: mujoco.MjSpec, beta: float) -> float:
        """Give the link's elastic forces the Rayleigh damping C = beta K (K: its own stiffness
        matrix); return the beta realised. A discretization that cannot realise it raises."""
        raise NotImplementedError(f"{self.discretization} links do not realise stiffness-proportional damping")

    def finalize(self, spec: mujoco.MjSpec) -> None:
        """Edit the parsed spec before compiling (e.g. correct vertex masses)."""

    def bind(self, model: mujoco.MjModel) -> None:
        """Resolve ids against the compiled model."""
        self.model = model
        self.root_id = model.body(self.root_body).id

    @property
    @abstractmethod
    def dofs(self) -> np.ndarray:
        """Indices of the link's own degrees of freedom in ``qvel``."""

    @abstractmethod
    def inplane_mask(self) -> np.ndarray:
        """Boolean mask over ``dofs``: True where a dof moves the link in its bending plane."""

    # ---- kinematics in the root frame -----------------------------------------------------
    def to_root(self, data: mujoco.MjData, points_world: np.ndarray) -> np.ndarray:
        """World points (N, 3) expressed in the link's root frame."""
        R = data.xmat[self.root_id].reshape(3, 3)
        return (np.asarray(points_world) - data.xpos[self.root_id]) @ R

    @abstractmethod
    def centerline(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(x_material (N,), points in the root frame (N, 3)) of the discretization's nodes."""

    @abstractmethod
    def deflection(self, data: mujoco.MjData, x) -> np.ndarray:
        """Transverse in-plane deflection w(x) [m] relative to the root frame."""

    @abstractmethod
    def slope(self, data: mujoco.MjData, x) -> np.ndarray:
        """Slope w'(x) [rad] relative to the root frame."""

    @abstractmethod
    def curvature(self, data: mujoco.MjData, x) -> np.ndarray:
        """Bending curvature w''(x) [1/m]."""

    def curvature_matrix(self, x) -> tuple[np.ndarray, np.ndarray] | None:
        """(W, qpos addresses) with w''(x) = W qpos[addresses] where the curvature is linear in
        the coordinates (so the loop can read all such sensors in one product); else None."""
        return None

    def curvature_operator(self, x) -> Callable[[mujoco.MjData], np.ndarray]:
        """A reader of w'' at the fixed points x, for instruments sampled in the loop; a
        discretization may precompute it (the chain's is one matrix product)."""
        x = self.check_x(x)
        return lambda data: self.curvature(data, x)

    def modal_operator(self, modes) -> Callable[[mujoco.MjData], np.ndarray]:
        """A reader of the modal coordinates q = <phi_i, w> on ``modes`` (``modal_projection``)."""
        x, P = modal_projection(self, modes)
        curvature = self.curvature_operator(x)
        return lambda data: P @ curvature(data)

    @abstractmethod
    def moment_pair_qfrc(self, data: mujoco.MjData, x1: float, x2: float, moment: float) -> np.ndarray:
        """Generalised force (nv,) of a bending-moment pair: -M at x1 and +M at x2 (x1 < x2).

        Inside [x1, x2] the beam carries the bending moment M (a PZT patch pair's effect,
        Crawley & de Luis); the resulting static curvature there is M / EI.
        """

    def moment_pair_operator(self, x1: float, x2: float) -> Callable[[mujoco.MjData, float, np.ndarray], None]:
        """An adder of the moment pair's generalised force on the fixed span [x1, x2] to a
        qfrc array, ``add(data, moment, qfrc)``, for actuators applied in the loop; a
        discretization may precompute it (the chain's is a fixed pattern on its hinges)."""
        return lambda data, moment, qfrc: np.add(qfrc, self.moment_pair_qfrc(data, x1, x2, moment), out=qfrc)

    def panel_breaks(self) -> np.ndarray:
        """Points where the curvature reconstruction may have a kink (quadrature panels of film
        sensors end there): every half element."""
        return self.element_length / 2.0 * np.arange(2 * self.elements + 1)

    def check_x(self, x) -> np.ndarray:
        x = np.atleast_1d(np.asarray(x, dtype=float))
        if np.any(x < -1e-12) or np.any(x > self.beam.length + 1e-12):
            raise ValueError(f"link {self.name!r}: x must lie in [0, {self.beam.length}] m")
        return x

    def region_overlap(self, lo: np.ndarray, hi: np.ndarray, x1: float, x2: float) -> np.ndarray:
        """Fraction of each region [lo_i, hi_i] covered by [x1, x2]."""
        self.check_x([x1, x2])
        if not x1 < x2:
            raise ValueError(f"link {self.name!r}: moment pair needs x1 < x2")
        return np.clip(np.minimum(hi, x2) - np.maximum(lo, x1), 0.0, None) / (hi - lo)


MODAL_GAUSS_ORDER = 4  # Gauss–Legendre points per element of the modal projection


def modal_projection(link: Link, modes) -> tuple[np.ndarray, np.ndarray]:
    """Points x and matrix P with modal coordinates q = P w''(x) from the link's curvature.

    ``modes``: mass-normalised shapes with ``omega`` and ``ddphi`` (``flexlink.analytic.Modes``).
    The stiffness form of q_i = <phi_i, w>: the modes satisfy int EI phi_i'' v'' dx =
    omega_i^2 <phi_i, v> for every admissible v, so q_i = int EI phi_i'' w'' dx / omega_i^2
    (Gauss–Legendre on each element). It needs no slope at the root and ignores rigid motion, so
    it holds on a hub and for the chain's kinked centre line, where the mass form
    (``Modes.project``) would need w'(0).
    """
    edges = np.linspace(0.0, link.beam.length, link.elements + 1)
    t, w = np.polynomial.legendre.leggauss(MODAL_GAUSS_ORDER)
    half = np.diff(edges)[:, None] / 2.0
    x = (edges[:-1, None] + half * (t + 1.0)).ravel()
    weights = (half * w).ravel()
    return x, link.beam.EI * modes.ddphi(x) * weights / modes.omega[:, None] ** 2


def linear_weights(nodes: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Matrix W (len(x), len(nodes)) of piecewise-linear interpolation, extrapolating linearly
    beyond the first and last node; nodes ascending."""
    k = np.clip(np.searchsorted(nodes, x) - 1, 0, len(nodes) - 2)
    t = (x - nodes[k]) / (nodes[k + 1] - nodes[k])
    W = np.zeros((len(x), len(nodes)))
    rows = np.arange(len(x))
    W[rows, k] = 1.0 - t
    W[rows, k + 1] = t
    return W


def digits(v) -> list[float]:
    """Numbers at 12 significant digits: the model's values as its MJCF text gave them before
    the rig was built through MjSpec, kept so that every result stays bit for bit the same."""
    return [float(f"{float(a):.12g}") for a in np.atleast_1d(v)]


def set_inertial(body: mujoco.MjsBody, mass: float, pos, diaginertia) -> None:
    """The body's explicit inertial (MJCF ``<inertial pos mass diaginertia>``)."""
    body.explicitinertial = True
    body.mass = digits(mass)[0]
    body.ipos = digits(pos)
    body.inertia = digits(diaginertia)


def add_joint(body: mujoco.MjsBody, name: str, kind, axis, stiffness: float = 0.0,
              damping: float = 0.0) -> mujoco.MjsJoint:
    """A joint of the body at its origin, with a spring (stiffness) and damper about its rest."""
    joint = body.add_joint(name=name, type=kind, axis=list(map(float, axis)))
    joint.stiffness[0] = digits(stiffness)[0]
    joint.damping[0] = digits(damping)[0]
    return joint

"""MuJoCo 4 flexcomp discrete elastic rod (Bergou et al. 2008): the beam is cut into n edges
of length l between n + 1 vertex point masses with three slide joints each, plus one twist
hinge per free edge; the edges are kept at length by the flex edge equality constraint.

Each interior vertex with adjacent edges l0, l1 stores the bending energy
EI phi^2 / (l0 + l1) of its turning angle phi, i.e. the continuum energy of a curvature
kappa = 2 phi / (l0 + l1) over its half edges. A clamp is a *ghost* edge of length
eps << l pinned with the root vertex, so the root vertex bends with stiffness
EI / (l + eps) over its half element, like the root hinge of the rigid-element chain; the
modes converge with second order in l. Pinning only the first real edge would make it rigid
(first order). A tip body is clamped to the rod the same way, by a ghost edge at x = L.

Masses are lumped: mu l on interior vertices, mu l / 2 at each end (the root's half moves
with the root body). Point masses lack the rotary inertia of the chain's rigid pieces, so
the error constant is larger: 24 elements keep the first three modes within 2 %. Each twist
hinge carries its edge's polar mass moment rho l (I_y + I_z).

The rod bends in the root frame's x-y plane; flexcomp has only solid circle and box
sections, so a tube is a circle of its outer radius whose moduli are scaled by
I_tube / I_circle, which reproduces its bending (EI) and torsional (GJ, J = 2 I) stiffness
exactly. A plate strip's rigidity D = EI / (1 - nu^2) enters the same way.

The rod is three-dimensional: it also bends out of plane (which sets the stable timestep)
and twists, and its weight sags it out of plane, which couples in-plane bending with
torsion (lateral-torsional coupling). Planar beam theory, and a linearisation at qpos0,
leave that coupling out. ``planar`` keeps the vertices in the bending plane (MuJoCo's
``dof="2d"``, which has no twist joints and needs the circle section): the in-plane modes
stay, and the timestep grows 10-25x.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from flexlink.beam import Beam, Rectangle
from flexlink.links.base import Link, Probe, digits, linear_weights, set_inertial

GHOST = 1e-3  # ghost edge length / element length
# Edge equality time constant, below any usable step: MuJoCo's refsafe raises it to 2 dt, the
# stiffest stable edge. The default (0.02 s) puts axial modes at a few Hz, where foreshortening
# of the bending motion turns into a spurious amplitude-dependent frequency shift.
EDGE_SOLREF = "1e-9 1"
JOINT_TYPES = {"slide": mujoco.mjtJoint.mjJNT_SLIDE, "hinge": mujoco.mjtJoint.mjJNT_HINGE}


def fmt(v) -> str:
    """Numbers as an MJCF attribute value (12 significant digits)."""
    return " ".join(f"{a:.12g}" for a in digits(v))


def _attributes(attrs: dict[str, str]) -> str:
    return " ".join(f'{k}="{v}"' for k, v in attrs.items())


class FlexLink(Link):
    discretization = "flex"
    default_elements = 24

    def __init__(self, name: str, beam: Beam, elements: int | None = None, planar: bool = False,
                 root_spring=None):
        super().__init__(name, beam, elements, root_spring)
        if any(span.ei != 0.0 for span in beam.spans):
            raise ValueError(f"link {name!r}: a flex rod has one EI (MuJoCo's flexcomp elasticity takes one "
                             "Young's modulus per flex): stiffer or softer segments and bonded patches need the "
                             "chain discretization (or mass = false on the patch)")
        if any(b.central_inertia > 0.0 or b.offset != 0.0 for b in beam.bodies):
            raise ValueError(f"link {name!r}: flex vertices only translate, so a point body on a flex rod is a "
                             "point mass (inertia = 0, offset = 0); give its rotary inertia on a chain link")
        self.has_payload = False
        self.planar = planar

    @classmethod
    def from_spec(cls, name, spec, beam=None):
        return cls(name, beam or spec.beam(), spec.elements, spec.planar, spec.root_spring)

    def vertex_masses(self) -> np.ndarray:
        """Lumped masses of the vertices 0..n: mu l inside, mu l / 2 at the ends on a uniform
        beam; otherwise int mu dx over each vertex's half elements, and each point body split
        between the two vertices around it by the linear weights that interpolate the rod
        (which keeps its mass and first moment)."""
        l, n, beam = self.element_length, self.elements, self.beam
        if beam.uniform:
            return np.array([beam.mu * l / 2] + [beam.mu * l] * (n - 1) + [beam.mu * l / 2])
        x = np.arange(n + 1) * l
        edges = np.clip(np.concatenate([[0.0], x[:-1] + l / 2, [beam.length]]), 0.0, beam.length)
        masses = np.array([beam.integrate(a, b) for a, b in zip(edges[:-1], edges[1:])])
        for body in beam.bodies:
            masses += body.mass * linear_weights(x, np.array([body.x]))[0]
        return masses

    @property
    def _axes(self) -> str:
        """The vertices' slide axes: x, y, z, or only the bending plane's x, y (``planar``:
        MuJoCo's ``dof="2d"``, no out-of-plane bending, so no gravity sag and a timestep set by
        twist, not by the stiff out-of-plane bending)."""
        return "xy" if self.planar else "xyz"

    @property
    def rod(self) -> str:
        """Name of the flexcomp; MuJoCo names its bodies ``<rod>_<point>`` and ``<rod>_twist*``."""
        return f"{self.name}_rod"

    @property
    def ghost(self) -> float:
        return GHOST * self.element_length

    def _points(self) -> np.ndarray:
        """Material x of the flexcomp points: root ghost, the n + 1 vertices, tip ghost."""
        x = np.concatenate([[-self.ghost], np.arange(self.elements + 1) * self.element_length])
        return np.append(x, self.beam.length + self.ghost) if self.has_payload else x

    def _free_vertices(self) -> range:
        """Indices i (x = i l) of the vertices that have their own slide joints."""
        return range(1, self.elements if self.has_payload else self.elements + 1)

    # ---- building -------------------------------------------------------------------------
    def _elasticity(self) -> tuple[dict, dict]:
        """(flexcomp, elasticity) attributes; moduli scaled so that MuJoCo's section has the
        beam's EI (plate rigidity included) and GJ. A planar rod must be a circle (MuJoCo's box
        section needs three vertex dofs): a rectangle is then a circle of its half depth with
        E scaled to the in-plane EI; its torsion (G J = 2 G I) is only approximate, and does not
        couple to in-plane bending at linear order."""
        section, material = self.beam.section, self.beam.material
        if isinstance(section, Rectangle) and not self.planar:
            # box half-sizes: the first lies along local y, the bending direction
            shape = {"section": "box", "sectionsize": fmt([section.thickness / 2, section.width / 2])}
            comp, i_model = {}, section.second_moment
        else:
            r = section.half_depth
            shape, comp, i_model = {"section": "circle"}, {"radius": f"{r:.12g}"}, math.pi * r**4 / 4
        scale = section.second_moment / i_model
        return comp, {"young": f"{self.beam.EI / i_model:.12g}", "shear": f"{material.shear * scale:.12g}",
                      "poisson": f"{material.poisson:.12g}", **shape}

    def build(self, spec, mount, pos=(0.0, 0.0, 0.0), payload=None):
        """The root body; the rod itself is MJCF (``flexcomp``), which ``flexlink.rig`` puts
        into it."""
        self.has_payload = payload is not None
        root = mount.add_body(name=self.root_body, pos=digits(pos), quat=[1.0, 0.0, 0.0, 0.0])
        self.add_root_spring(root)
        # the root vertex's half element moves with the root body; on a compliant clamp it
        # turns about x = 0 with the half element's rotary inertia, mu (l/2)^3 / 3
        half = self.element_length / 2
        inertia = self.beam.integrate(0.0, half, 2) if self.root_spring is not None else 0.0
        set_inertial(root, self.vertex_masses()[0], [0, 0, 0], [inertia] * 3)
        if payload is not None:
            self._attach_payload(root, *payload)

    def flexcomp(self) -> str:
        """The rod as an MJCF ``<flexcomp>`` of the root body. MuJoCo expands a flexcomp in its
        XML parser only: MjSpec's ``make_flex`` has no ``point``, ``element`` or ``pin`` for a
        ``direct`` one, and a flexcomp parsed apart and attached moves the twist bodies, which
        MuJoCo puts under the world, into the attachment's body."""
        x = self._points()
        pins = [0, 1] + ([len(x) - 2, len(x) - 1] if self.has_payload else [])
        comp, elastic = self._elasticity()
        attrs = {"name": self.rod, "type": "direct", "dim": "1", "dof": "2d" if self.planar else "full",
                 "mass": f"{self.beam.mass:.12g}", "rgba": "0.75 0.6 0.3 1", **comp,
                 "point": " ".join(f"{xi:.12g} 0 0" for xi in x),
                 "element": " ".join(f"{k} {k + 1}" for k in range(len(x) - 1))}
        return (f"<flexcomp {_attributes(attrs)}><elasticity {_attributes(elastic)}/>"
                f'<edge equality="true" solref="{EDGE_SOLREF}"/><contact contype="0" conaffinity="0"/>'
                f'<pin id="{" ".join(map(str, pins))}"/></flexcomp>')

    def set_stiffness_damping(self, spec, beta):
        """MuJoCo's rod elasticity has Rayleigh damping built in: ``elasticity/damping`` [s]
        scales its bending and twist stiffness into the damping matrix."""
        spec.flex(self.rod).damping = beta
        return beta

    def _attach_payload(self, root: mujoco.MjsBody, mass: float, offset: float, inertia: float) -> None:
        """The payload body carries the tip vertex (mass mu l / 2) and the tip ghost edge; it
        moves on three slides and three hinges at the tip point (slides x, y and hinge z when
        planar)."""
        half = self.vertex_masses()[-1]
        m = mass + half
        c = mass * offset / m
        # a point payload (I_t = 0) still needs rotary inertia for its hinges: at least that of
        # the half element it carries, about the tip
        icm = max(inertia, half * self.element_length**2 / 12) - m * c**2
        body = root.add_body(name=self._payload_body, pos=digits([self.beam.length, 0, 0]))
        for name, (kind, axis) in zip(self._payload_joints(), self._payload_axes()):
            body.add_joint(name=name, type=JOINT_TYPES[kind], axis=list(np.eye(3)[axis]))
        set_inertial(body, m, [c, 0, 0], [icm] * 3)

    @property
    def _payload_body(self) -> str:
        return f"{self.name}_payload"

    def _payload_axes(self) -> list[tuple[str, int]]:
        """(joint type, axis) of the payload's joints: slides, then hinges about the tip point."""
        slides = [("slide", k) for k in range(len(self._axes))]
        return slides + ([("hinge", 2)] if self.planar else [("hinge", k) for k in range(3)])

    def _payload_joints(self) -> list[str]:
        return [f"{self._payload_body}_{'' if kind == 'slide' else 'r'}{'xyz'[axis]}"
                for kind, axis in self._payload_axes()]

    def _vertex_joints(self, i: int) -> list[str]:
        return [f"{self.name}_v{i}_{a}" for a in self._axes]

    def _twist_joints(self) -> list[str]:
        """MuJoCo's twist hinges of the free edges (the clamped ghost edges have none; a planar
        rod has none at all)."""
        if self.planar:
            return []
        n = self.elements
        last = f"{self.rod}_twist_{n}" if self.has_payload else f"{self.rod}_twist"
        return [f"{self.rod}_twist_{e}" for e in range(1, n)] + [last]

    def finalize(self, spec: mujoco.MjSpec) -> None:
        """Lumped vertex masses, twist inertias, names for the vertex slides (for tendons) and,
        with a payload, the tip vertex and ghost re-pointed to the payload body."""
        l, masses = self.element_length, self.vertex_masses()
        for i in self._free_vertices():
            body = spec.body(f"{self.rod}_{i + 1}")
            body.mass = masses[i]
            for joint, name in zip(body.joints, self._vertex_joints(i)):
                joint.name = name
        section = self.beam.section
        polar = self.beam.material.density * l * (section.second_moment + section.second_moment_out_of_plane)
        for name in self._twist_joints():
            spec.body(name).inertia = [polar] * 3
        if self.has_payload:
            flex = spec.flex(self.rod)
            bodies, vert = list(flex.vertbody), np.array(flex.vert).reshape(-1, 3)
            bodies[-2:] = [self._payload_body] * 2
            vert[-2:, 0] -= self.beam.length
            flex.vertbody, flex.vert = bodies, vert.ravel().tolist()

    def attach_probe(self, spec, x, name):
        """Sites on the (at most two) vertices around x with linear weights, as the rod's
        deflection is interpolated; vertex bodies only translate (frames parallel to the root
        frame), the payload turns with the tip."""
        x = float(self.check_x(x)[0])
        l, n = self.element_length, self.elements
        i = min(int(x // l), n - 1)
        t = x / l - i
        probes = []
        for k, (vertex, weight) in enumerate(((i, 1.0 - t), (i + 1, t))):
            if weight <= 1e-12:
                continue
            if vertex == 0:
                body, turns = self.root_body, False
            elif vertex == n and self.has_payload:
                body, turns = self._payload_body, True
            else:
                body, turns = f"{self.rod}_{vertex + 1}", False
            site = f"{name}_{k}"
            spec.body(body).add_site(name=site, pos=[0.0, 0.0, 0.0])
            probes.append(Probe(site, weight, turns))
        return probes

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        joints = [(j, True) for j in self.root_spring_joints()]
        joints += [(j, a == "y") for i in self._free_vertices() for j, a in zip(self._vertex_joints(i), self._axes)]
        joints += [(j, False) for j in self._twist_joints()]
        if self.has_payload:  # in plane: slide y and hinge z
            joints += [(j, (kind, axis) in (("slide", 1), ("hinge", 2)))
                       for j, (kind, axis) in zip(self._payload_joints(), self._payload_axes())]
        self._dofs = np.array([model.joint(j).dofadr[0] for j, _ in joints])
        self._inplane = np.array([inplane for _, inplane in joints])
        flex = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_FLEX, self.rod)
        adr, num = model.flex_vertadr[flex], model.flex_vertnum[flex]
        self._vert = np.arange(adr, adr + num)  # flex vertices: root ghost, vertices 0..n, tip ghost
        self._vert_body = model.flex_vertbodyid[self._vert]
        self._x = np.arange(self.elements + 1) * self.element_length

    @property
    def dofs(self) -> np.ndarray:
        return self._dofs

    def inplane_mask(self) -> np.ndarray:
        return self._inplane

    # ---- kinematics in the root frame -----------------------------------------------------
    def _vertices_root(self, data) -> np.ndarray:
        """All flex vertices (ghosts included) in the root frame."""
        return self.to_root(data, data.flexvert_xpos[self._vert])

    def _edges(self, data) -> np.ndarray:
        """In-plane (root x-y) projections of all edges, ghosts included."""
        return np.diff(self._vertices_root(data), axis=0)[:, :2]

    def _turning(self, data) -> np.ndarray:
        """Signed in-plane turning angle phi at every vertex between two edges."""
        e = self._edges(data)
        cross = e[:-1, 0] * e[1:, 1] - e[:-1, 1] * e[1:, 0]
        return np.arctan2(cross, np.sum(e[:-1] * e[1:], axis=1))

    def _edge_lengths(self) -> np.ndarray:
        return np.diff(self._points())

    def centerline(self, data):
        return self._x.copy(), self._vertices_root(data)[1 : self.elements + 2]

    def deflection(self, data, x):
        x = self.check_x(x)
        return linear_weights(self._x, x) @ self._vertices_root(data)[1 : self.elements + 2, 1]

    def slope(self, data, x):
        """Edge angles, taken at the edge midpoints (the ghost edges give the end slopes),
        interpolated linearly."""
        x = self.check_x(x)
        pts = self._points()
        e = self._edges(data)
        return linear_weights(0.5 * (pts[:-1] + pts[1:]), x) @ np.arctan2(e[:, 1], e[:, 0])

    def curvature(self, data, x):
        """kappa_i = 2 phi_i / (l0 + l1) at the vertices (zero at a free tip), interpolated
        linearly: exact at the vertices for a linear bending moment."""
        x = self.check_x(x)
        phi = self._turning(data)
        le = self._edge_lengths()
        kappa = np.zeros(self.elements + 1)
        kappa[: len(phi)] = 2 * phi / (le[:-1] + le[1:])
        return linear_weights(self._x, x) @ kappa

    def moment_pair_qfrc(self, data, x1, x2, moment):
        """Each bending vertex i takes the torque tau_i = M * (share of its region
        [x_i - l0/2, x_i + l1/2] inside [x1, x2]), the work conjugate of phi_i, applied as
        forces through d phi_i / d(vertex positions). A free tip's last half element carries
        no bending in this model, so a pair reaching into it acts only up to L - l/2."""
        le = self._edge_lengths()
        xv = self._points()[1 : 1 + len(le) - 1]
        tau = moment * self.region_overlap(xv - le[:-1] / 2, xv + le[1:] / 2, x1, x2)
        e = self._edges(data)
        grad = np.column_stack([-e[:, 1], e[:, 0], np.zeros(len(e))]) / np.sum(e * e, axis=1)[:, None]
        force = np.zeros((len(e) + 1, 3))  # root frame; grad = d theta_e / d (end vertex of edge e)
        force[:-2] += tau[:, None] * grad[:-1]
        force[1:-1] -= tau[:, None] * (grad[:-1] + grad[1:])
        force[2:] += tau[:, None] * grad[1:]
        force = force @ data.xmat[self.root_id].reshape(3, 3).T
        qfrc = np.zeros(self.model.nv)
        for f, p, b in zip(force, data.flexvert_xpos[self._vert], self._vert_body):
            mujoco.mj_applyFT(self.model, data, f, np.zeros(3), p, int(b), qfrc)
        return qfrc

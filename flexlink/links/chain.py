"""Rigid-finite-element chain (Wittbrodt, Adamiec-Wojcik & Wojciech, *Dynamics of Flexible
Multibody Systems*, 2006): the beam is cut into n elements of length l; each element's
flexibility is lumped into a hinge of stiffness EI / l at its midpoint, so the rigid pieces
are a half element at each end and n - 1 full elements between. Planar bending about the
root frame's z axis; the modes converge with second order in l.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from flexlink.links.base import Link, Probe, fmt


class ChainLink(Link):
    discretization = "chain"
    default_elements = 20

    def _inertial(self, body: ET.Element, length: float) -> None:
        """Mass mu*length at the piece's centre with the Euler–Bernoulli rotary inertia
        m length^2 / 12 about the bending axis (no section rotary inertia). Only I_zz enters
        planar bending; I_xx, I_yy are bounded so the compiler's triangle inequality holds."""
        m = self.beam.mu * length
        h = 2.0 * self.beam.section.half_depth
        izz = m * length**2 / 12.0
        ixx = min(m * h**2 / 6.0, izz)
        ET.SubElement(body, "inertial", pos=fmt([length / 2, 0, 0]), mass=f"{m:.12g}",
                      diaginertia=fmt([ixx, izz, izz]))
        ET.SubElement(body, "geom", type="capsule", fromto=fmt([0, 0, 0, length, 0, 0]),
                      size=f"{h / 2:.6g}", mass="0", contype="0", conaffinity="0", group="1",
                      rgba="0.75 0.6 0.3 1")

    def mjcf(self, pos=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0)) -> ET.Element:
        n, l = self.elements, self.element_length
        k = self.beam.EI / l
        root = ET.Element("body", name=self.root_body, pos=fmt(pos), quat=fmt(quat))
        self._inertial(root, l / 2)
        parent, offset = root, l / 2
        for j in range(n):
            seg = ET.SubElement(parent, "body", name=f"{self.name}_seg{j + 1}", pos=fmt([offset, 0, 0]))
            ET.SubElement(seg, "joint", name=f"{self.name}_hinge{j}", type="hinge", axis="0 0 1",
                          stiffness=f"{k:.12g}")
            length = l / 2 if j == n - 1 else l
            self._inertial(seg, length)
            parent, offset = seg, l
        ET.SubElement(parent, "site", name=f"{self.name}_tip", pos=fmt([l / 2, 0, 0]))
        return root

    def set_stiffness_damping(self, spec, beta):
        """The chain's stiffness matrix is diagonal in its hinge angles, K = diag(k_j), so
        C = beta K is joint damping beta k_j on each hinge."""
        for j in range(self.elements):
            joint = spec.joint(f"{self.name}_hinge{j}")
            joint.damping[0] = beta * joint.stiffness[0]
        return beta

    def attach_tip_body(self, root: ET.Element, mass: float, offset: float, inertia: float) -> None:
        tip_seg = root.find(f".//body[@name='{self.name}_seg{self.elements}']")
        body = ET.SubElement(tip_seg, "body", name=f"{self.name}_payload", pos=fmt([self.element_length / 2, 0, 0]))
        icm = max(inertia - mass * offset**2, 1e-12)
        ET.SubElement(body, "inertial", pos=fmt([offset, 0, 0]), mass=f"{mass:.12g}", diaginertia=fmt([icm] * 3))

    def attach_probe(self, spec, x, name):
        """One site on the rigid piece that carries x."""
        x = self.check_x(x)
        j = int(self._piece(x)[0])
        body = spec.body(self.root_body if j == 0 else f"{self.name}_seg{j}")
        site = f"{name}_0"
        body.add_site(name=site, pos=[float(x[0] - self._piece_start[j]), 0.0, 0.0])
        return [Probe(site, 1.0, True)]

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        n, l = self.elements, self.element_length
        self._hinge_dof = np.array([model.joint(f"{self.name}_hinge{j}").dofadr[0] for j in range(n)])
        self._hinge_qpos = np.array([model.joint(f"{self.name}_hinge{j}").qposadr[0] for j in range(n)])
        self._bodies = np.array([self.root_id] + [model.body(f"{self.name}_seg{j + 1}").id for j in range(n)])
        # piece j spans [start_j, end_j]; its frame origin is at start_j
        self._piece_start = np.concatenate([[0.0], (np.arange(n) + 0.5) * l])
        self._hinge_x = (np.arange(n) + 0.5) * l

    @property
    def dofs(self) -> np.ndarray:
        return self._hinge_dof

    def inplane_mask(self) -> np.ndarray:
        return np.ones(self.elements, bool)

    def _piece(self, x: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self._piece_start, x, side="right") - 1, 0, self.elements)

    def _points_root(self, data, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        j = self._piece(x)
        b = self._bodies[j]
        local = np.zeros((len(x), 3))
        local[:, 0] = x - self._piece_start[j]
        R = data.xmat[b].reshape(-1, 3, 3)
        world = data.xpos[b] + np.einsum("nij,nj->ni", R, local)
        return self.to_root(data, world), b

    def centerline(self, data):
        x = np.concatenate([self._piece_start, [self.beam.length]])
        return x, self._points_root(data, x)[0]

    def deflection(self, data, x):
        return self._points_root(data, self.check_x(x))[0][:, 1]

    def slope(self, data, x):
        b = self._bodies[self._piece(self.check_x(x))]
        R0 = data.xmat[self.root_id].reshape(3, 3)
        axis = data.xmat[b].reshape(-1, 3, 3)[:, :, 0] @ R0
        return np.arctan2(axis[:, 1], axis[:, 0])

    def curvature(self, data, x):
        """Hinge j's angle q_j is the curvature integrated over element j = [j l, (j + 1) l]. On
        each element the curvature is the line with mean q_j / l and the slope of the neighbouring
        means (central differences, one-sided at the ends): exact for linear moments, and it keeps
        the lumping, int_j w'' dx = q_j, so integrals int b w'' dx (film sensors) err by O(l^4)
        for smooth b and w, where interpolating the means as midpoint values errs by O(l^2)."""
        return self._curvature_matrix(self.check_x(x)) @ data.qpos[self._hinge_qpos]

    def curvature_operator(self, x):
        """The curvature is linear in the hinge angles: one precomputed matrix product."""
        W, adr = self._curvature_matrix(self.check_x(x)), self._hinge_qpos
        return lambda data: W @ data.qpos[adr]

    def _curvature_matrix(self, x: np.ndarray) -> np.ndarray:
        """W with w''(x) = W q (q: hinge angles)."""
        l = self.element_length
        mean = np.eye(self.elements) / l
        j = np.clip((x // l).astype(int), 0, self.elements - 1)
        return mean[j] + np.gradient(mean, l, axis=0)[j] * (x - self._hinge_x[j])[:, None]

    def moment_pair_qfrc(self, data, x1, x2, moment):
        l = self.element_length
        lo = np.arange(self.elements) * l
        frac = self.region_overlap(lo, lo + l, x1, x2)
        qfrc = np.zeros(self.model.nv)
        qfrc[self._hinge_dof] = moment * frac
        return qfrc

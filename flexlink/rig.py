"""Layer 3: build a rig — the compiled MuJoCo model of a scenario with its links bound.

For now the arm is a *bench*: each link sits on its own mount (clamped, pinned, or on a hub
rotor) with an optional tip body, the benches side by side along y. The plane of bending is
horizontal (x–y) and gravity points along -z, so gravity does not load the bending modes.

Building takes three compiles: (1) the structure; (2) with modal-damping tendons designed
from the linearisation of (1); (3) with the timestep chosen from the fastest mode.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import mujoco
import numpy as np

from flexlink import modal
from flexlink.links import DISCRETIZATIONS, Link
from flexlink.scenario import LinkSpec, Scenario

BENCH_SPACING = 0.3  # m between neighbouring benches along y
DT_SAFETY = 0.5  # dt = DT_SAFETY * 2 / omega_max (semi-implicit Euler is stable for omega dt < 2)
DT_MAX = 1e-3
TINY_INERTIA = 1e-9
INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "discrete": mujoco.mjtIntegrator.mjINT_DISCRETE,
}


@dataclass
class Rig:
    scenario: Scenario
    spec: mujoco.MjSpec
    model: mujoco.MjModel
    data: mujoco.MjData
    links: dict[str, Link]
    mount_joints: dict[str, list[str]] = field(default_factory=dict)

    def system_dofs(self, name: str) -> np.ndarray:
        """The dofs of a link together with its mount joints (a free hub)."""
        extra = [self.model.joint(j).dofadr[0] for j in self.mount_joints[name]]
        return np.concatenate([np.array(extra, dtype=int), self.links[name].dofs])

    def inplane_mask(self, name: str) -> np.ndarray:
        link = self.links[name]
        return np.concatenate([np.ones(len(self.mount_joints[name]), bool), link.inplane_mask()])

    def linearise(self, name: str) -> modal.Linearisation:
        return modal.linearise(self.model, self.system_dofs(name))

    def bending_modes(self, name: str) -> tuple[modal.ModelModes, np.ndarray]:
        """Model modes of a link's bench and the indices of its in-plane elastic modes."""
        modes = modal.model_modes(self.linearise(name))
        return modes, modes.elastic(self.inplane_mask(name))

    def recompile(self) -> None:
        """Compile the (edited) spec again and rebind the links; fresh data at qpos0."""
        self.model = _compile(self.spec, self.links)
        self.data = mujoco.MjData(self.model)

    @property
    def integrator(self) -> str:
        return next(k for k, v in INTEGRATORS.items() if v == self.model.opt.integrator)

    def to_xml(self) -> str:
        return self.spec.to_xml()


def _mount(world: ET.Element, name: str, spec: LinkSpec, link: Link, y: float) -> list[str]:
    """Place the link's root body on its mount; return the names of the mount's joints."""
    root = spec.root
    if root.kind == "clamped":
        world.append(link.mjcf(pos=(0.0, y, 0.0)))
        return []
    inertia = root.inertia if root.kind == "hub" else 0.0
    offset = root.offset if root.kind == "hub" else 0.0
    hub = ET.SubElement(world, "body", name=f"{name}_hub", pos=f"0 {y:.12g} 0")
    izz = max(inertia, TINY_INERTIA)
    ET.SubElement(hub, "inertial", pos="0 0 0", mass="1e-6", diaginertia=f"{izz:.12g} {izz:.12g} {izz:.12g}")
    joints = []
    if not (root.kind == "hub" and root.locked):
        ET.SubElement(hub, "joint", name=f"{name}_hub_joint", type="hinge", axis="0 0 1")
        joints.append(f"{name}_hub_joint")
    hub.append(link.mjcf(pos=(offset, 0.0, 0.0)))
    return joints


def _compile(spec: mujoco.MjSpec, links: dict[str, Link]) -> mujoco.MjModel:
    model = spec.compile()
    for link in links.values():
        link.bind(model)
    return model


def build(scenario: Scenario) -> Rig:
    mj = ET.Element("mujoco", model=scenario.name)
    ET.SubElement(mj, "compiler", angle="radian", autolimits="true")
    ET.SubElement(mj, "option", gravity="0 0 -9.81")
    world = ET.SubElement(mj, "worldbody")
    links: dict[str, Link] = {}
    mount_joints: dict[str, list[str]] = {}
    for i, (name, ls) in enumerate(scenario.links.items()):
        link = DISCRETIZATIONS[ls.discretization](name, ls.beam(), ls.elements)
        mount_joints[name] = _mount(world, name, ls, link, i * BENCH_SPACING)
        if ls.tip.kind == "body":
            link.attach_tip_body(world.find(f".//body[@name='{link.root_body}']"),
                                 ls.tip.mass, ls.tip.offset, ls.tip.inertia)
        links[name] = link
    spec = mujoco.MjSpec.from_string(ET.tostring(mj, encoding="unicode"))
    for link in links.values():
        link.finalize(spec)
    model = _compile(spec, links)
    rig = Rig(scenario, spec, model, mujoco.MjData(model), links, mount_joints)

    for name, ls in scenario.links.items():
        if ls.damping_ratios:
            _add_modal_dampers(rig, name, ls.damping_ratios)
    rig.model = _compile(spec, links)
    _choose_integration(rig)
    rig.recompile()
    return rig


def _add_modal_dampers(rig: Rig, name: str, ratios: list[float]) -> None:
    modes, bending = rig.bending_modes(name)
    if len(bending) < len(ratios):
        raise ValueError(f"link {name!r}: only {len(bending)} bending modes for {len(ratios)} damping ratios")
    joint_names = [rig.model.joint(rig.model.dof_jntid[d]).name for d in rig.system_dofs(name)]
    for i, (coef, damping) in enumerate(modal.modal_dampers(modes, bending[: len(ratios)], ratios)):
        tendon = rig.spec.add_tendon(name=f"{name}_mode{i + 1}_damper")
        tendon.damping = [damping, 0.0, 0.0]
        for joint, c in zip(joint_names, coef):
            if c != 0.0:
                tendon.wrap_joint(joint, float(c))


def _choose_integration(rig: Rig) -> None:
    """Semi-implicit Euler by default: it is symplectic, so it adds no numerical damping to
    undamped modes (and O(zeta omega dt) relative error to damped ones), unlike the
    implicit-Euler-like ``discrete`` integrator (about omega dt / 2)."""
    sim = rig.scenario.simulation
    integrator = "Euler" if sim.integrator == "auto" else sim.integrator
    rig.spec.option.integrator = INTEGRATORS[integrator]
    if sim.dt == "auto":
        omega_max = max(modal.model_modes(rig.linearise(n)).omega.max() for n in rig.links)
        dt = modal.nice_timestep(min(DT_MAX, DT_SAFETY * 2.0 / omega_max))
    else:
        dt = sim.dt
    rig.spec.option.timestep = dt

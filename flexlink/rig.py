"""Layer 3: build a rig — the compiled MuJoCo model of a scenario: its arm (``flexlink.arms``,
the bench by default) with the links placed on their mounts and bound.

The plane of bending is horizontal (x–y) and gravity (``simulation.gravity``) points along -z,
so it does not load the chain's bending modes; the 3D flex rod sags out of plane under it, which
is why the air-supported LSM scenarios set it to zero.

Building compiles (1) the structure, pinned tips' constraints included, and what the
instruments attach (motors, sites); (2) with modal-damping
tendons designed per link from the linearisation of (1); (3) with the timestep chosen from the
fastest mode. A link's dampers are designed on its own system at the reference configuration
qpos0: its dofs and mount joints, every other dof held, pinned tips as exact constraints — in
the coupled arms the LSM's outer link with shoulder and elbow, a 3-PRR link with its revolute
and its tip on the platform, which the other (held) links fix. The tendons are fixed tendons
over those joints, so the damping matrix is constant in joint space: modal at qpos0, and only
approximately so in other configurations or where the other links move too.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from flexlink import modal
from flexlink.arms import Arm
from flexlink.links import DISCRETIZATIONS, Link
from flexlink.registry import ARMS
from flexlink.scenario import Scenario

DT_SAFETY = 0.5  # dt = DT_SAFETY * 2 / omega_max (semi-implicit Euler is stable for omega dt < 2)
DT_MAX = 1e-3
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
    arm: Arm
    spec: mujoco.MjSpec
    model: mujoco.MjModel
    data: mujoco.MjData
    links: dict[str, Link]
    mount_joints: dict[str, list[str]] = field(default_factory=dict)

    def _free_mount_dofs(self, name: str) -> list[int]:
        """Dofs of the link's mount joints that are free to vibrate: a joint with Coulomb
        friction is held, since vibration torques below the breakaway torque do not turn it
        (seed 004: the harmonic drive's hub does not rotate in free vibration)."""
        dofs = [self.model.joint(j).dofadr[0] for j in self.mount_joints[name]]
        return [d for d in dofs if self.model.dof_frictionloss[d] == 0.0]

    def mount_state(self, name: str) -> tuple[bool, float]:
        """(held, armature): whether friction holds the link's mount joints, and the reflected
        inertia that drives add to them (N^2 J_r)."""
        dofs = [self.model.joint(j).dofadr[0] for j in self.mount_joints[name]]
        held = bool(dofs) and len(self._free_mount_dofs(name)) < len(dofs)
        return held, float(sum(self.model.dof_armature[d] for d in dofs))

    def system_dofs(self, name: str) -> np.ndarray:
        """The dofs of a link together with its free mount joints (a hub, the LSM's shoulder)."""
        return np.concatenate([np.array(self._free_mount_dofs(name), dtype=int), self.links[name].dofs])

    def inplane_mask(self, name: str) -> np.ndarray:
        link = self.links[name]
        return np.concatenate([np.ones(len(self._free_mount_dofs(name)), bool), link.inplane_mask()])

    def linearise(self, name: str) -> modal.Linearisation:
        """The link's system, every other dof held; soft pin constraints included as MuJoCo
        realises them, their Jacobian in ``G``."""
        dofs = self.system_dofs(name)
        lin = modal.linearise(self.model, dofs)
        lin.G = self.arm.pin_jacobian(self.model, dofs)
        return lin

    def bending_modes(self, name: str) -> tuple[modal.ModelModes, np.ndarray]:
        """Model modes of a link's system (pinned tips held exactly) and the indices of its
        in-plane elastic modes."""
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


def _compile(spec: mujoco.MjSpec, links: dict[str, Link]) -> mujoco.MjModel:
    model = spec.compile()
    for link in links.values():
        link.bind(model)
    return model


def build(scenario: Scenario, attach: Callable[[Rig], None] | None = None) -> Rig:
    """Compile the scenario's arm and links. ``attach(rig)`` may edit ``rig.spec`` once the
    structure stands (instruments: motors' reflected inertia and friction, probe sites), so that
    the dampers and the timestep are designed for the rig as it will run."""
    config = scenario.arm or ARMS.get("bench").Config()
    arm = ARMS.get(config.kind)(config, scenario.links, name=scenario.name, gravity=scenario.simulation.gravity,
                                source=scenario.source)
    mj = arm.document()
    links: dict[str, Link] = {}
    for name, ls in scenario.links.items():
        links[name] = DISCRETIZATIONS[ls.discretization].from_spec(name, ls)
        arm.place(mj, name, ls, links[name])
    spec = mujoco.MjSpec.from_string(ET.tostring(mj, encoding="unicode"))
    for link in links.values():
        link.finalize(spec)
    model = _compile(spec, links)
    arm.pin_tips(spec, model, links)
    model = _compile(spec, links)
    mount_joints = {name: arm.mount_joints(model, link) for name, link in links.items()}
    rig = Rig(scenario, arm, spec, model, mujoco.MjData(model), links, mount_joints)
    if attach is not None:
        attach(rig)
        rig.model = _compile(spec, links)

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
        # unconstrained modes: the soft pins' own dynamics count here
        omega_max = max(modal.model_modes(modal.linearise(rig.model, rig.system_dofs(n))).omega.max()
                        for n in rig.links)
        limits = [DT_MAX, DT_SAFETY * 2.0 / omega_max, rig.arm.timestep_limit or DT_MAX]
        dt = modal.nice_timestep(min(limits))
    else:
        dt = sim.dt
        if rig.arm.timestep_limit and dt > rig.arm.timestep_limit * (1 + 1e-9):
            raise rig.arm.error("simulation.dt", f"{dt:g} s softens the pinned tips: at most "
                                f"arm.constraint_timeconst / 2 = {rig.arm.timestep_limit:g} s")
    rig.spec.option.timestep = dt

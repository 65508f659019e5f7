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

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction

import mujoco
import numpy as np

from flexlink import modal
from flexlink.arms import Arm
from flexlink.links import DISCRETIZATIONS, Link
from flexlink.registry import ARMS
from flexlink.scenario import Scenario

DT_MARGIN = 0.9  # dt <= DT_MARGIN x the stability limit of semi-implicit Euler (stability_limit)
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
    """Listed modes: exactly the requested ratios; every mode above: stiffness-proportional
    damping continuing from the last listed one, zeta(omega) = zeta_k omega / omega_k.

    The second is Rayleigh damping C_s = beta K with beta = 2 zeta_k / omega_k, realised on the
    link's own elastic dofs (``Link.set_stiffness_damping``; the chain's K is diagonal in its
    hinge angles, so C_s is joint damping beta k_j). Being proportional to K it is diagonal in
    the modes, phi_i^T C_s phi_i = beta omega_i^2, and leaves rigid-body modes undamped. The
    modal tendons then add what the listed modes lack, 2 zeta_i omega_i - beta omega_i^2 (which
    is negative for a listed mode below the line zeta_k omega / omega_k: the sum stays exact)."""
    modes, bending = rig.bending_modes(name)
    if len(bending) < len(ratios):
        raise ValueError(f"link {name!r}: only {len(bending)} bending modes for {len(ratios)} damping ratios")
    listed = bending[: len(ratios)]
    beta = 2.0 * ratios[-1] / modes.omega[listed[-1]]
    if beta > 0.0:
        _set_stiffness_damping(rig, name, beta, modes.omega[listed[-1]], listed[-1])
    joint_names = [rig.model.joint(rig.model.dof_jntid[d]).name for d in rig.system_dofs(name)]
    for i, (coef, damping) in enumerate(modal.modal_dampers(modes, listed, ratios)):
        tendon = rig.spec.add_tendon(name=f"{name}_mode{i + 1}_damper")
        tendon.damping = [damping - beta * modes.omega[listed[i]] ** 2, 0.0, 0.0]
        for joint, c in zip(joint_names, coef):
            if c != 0.0:
                tendon.wrap_joint(joint, float(c))


def _set_stiffness_damping(rig: Rig, name: str, beta: float, omega: float, mode: int) -> None:
    """Realise C = beta K on the link, checked on the model's own linearisation: where the
    discretization's coefficient maps to the modes by a constant factor (MuJoCo's box-section
    rod damps its in-plane bending 20x for a 20:1 section, its twist 1x), rescale it."""
    link = rig.links[name]
    link.set_stiffness_damping(rig.spec, beta)
    rig.model = _compile(rig.spec, rig.links)
    realised = 2.0 * modal.model_modes(rig.linearise(name)).damping_ratio[mode] / omega
    if abs(realised / beta - 1.0) > 1e-6:
        link.set_stiffness_damping(rig.spec, beta * beta / realised)


def sample_period(scenario: Scenario) -> float:
    """The longest period T that every sample clock's period (each controller's 1 / rate and
    1 / ``simulation.record_rate``) is a whole multiple of: their greatest common divisor, the
    fastest period whenever the others are multiples of it."""
    rates = [c.rate for c in scenario.controllers.values()] + [scenario.simulation.record_rate]
    periods = [Fraction(1.0 / r).limit_denominator(10**9) for r in rates]
    num = math.gcd(*(p.numerator for p in periods))
    den = math.lcm(*(p.denominator for p in periods))
    return num / den


def stability_limit(omega: np.ndarray, zeta_explicit: np.ndarray, zeta_implicit: np.ndarray) -> float:
    """Largest step of semi-implicit Euler that keeps every mode stable, for x'' + 2 zeta_e
    omega x' (explicit) + 2 zeta_i omega x' (implicit) + omega^2 x = 0: with a = omega h and
    b_e, b_i = 2 zeta_e a, 2 zeta_i a the one-step map has determinant (1 - b_e) / (1 + b_i)
    and trace 1 + (1 - b_e - a^2) / (1 + b_i), and |trace| < 1 + det gives
    a < 2 (sqrt(1 + z^2) + z), z = zeta_i - zeta_e (2 / omega undamped). MuJoCo's Euler
    integrates joint damping implicitly (``eulerdamp``), the tendon dampers explicitly."""
    ok = omega > 0
    z = zeta_implicit[ok] - zeta_explicit[ok]
    return float(np.min(2.0 / omega[ok] * (np.sqrt(1.0 + z**2) + z)))


def modal_stability_limit(rig: Rig, name: str) -> float:
    """``stability_limit`` of a link's unconstrained system (the soft pins' own dynamics count
    here), its joint damping implicit as MuJoCo's Euler treats it."""
    m = rig.model
    modes = modal.model_modes(modal.linearise(m, rig.system_dofs(name)))
    joint = np.diag(m.dof_damping[modes.lin.dofs])
    euler_damp = not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    implicit = np.einsum("ij,ik,kj->j", modes.shapes, joint, modes.shapes) / (2 * np.maximum(modes.omega, 1e-300))
    if m.opt.integrator != INTEGRATORS["Euler"] or not euler_damp:
        implicit = np.zeros_like(implicit)  # all explicit: RK4 and the implicit ones are at least as stable
    return stability_limit(modes.omega, modes.damping_ratio - implicit, implicit)


def idle_stages(m: mujoco.MjModel) -> int:
    """MuJoCo disable flags for the pipeline stages that cannot act on this model, skipped
    without changing a result (the seed-004 bare chain: ~10 % per step): collision when no
    geom or flex can touch another (no explicit pairs, every contype or every conaffinity 0),
    and the constraint solver when, besides, nothing else makes a constraint row (equalities,
    friction loss, joint or tendon limits)."""
    D = mujoco.mjtDisableBit
    types = np.concatenate([m.geom_contype, m.flex_contype])
    affinities = np.concatenate([m.geom_conaffinity, m.flex_conaffinity])
    if m.npair or (np.any(types) and np.any(affinities)):
        return 0
    rows = (m.neq or np.any(m.dof_frictionloss) or np.any(m.tendon_frictionloss)
            or np.any(m.jnt_limited) or np.any(m.tendon_limited))
    return D.mjDSBL_CONTACT | (0 if rows else D.mjDSBL_CONSTRAINT)


def _choose_integration(rig: Rig) -> None:
    """Semi-implicit Euler by default: it is symplectic, so it adds no numerical damping to
    undamped modes (and O(zeta omega dt) relative error to damped ones), unlike the
    implicit-Euler-like ``discrete`` integrator (about omega dt / 2).

    ``dt = "auto"``: the largest whole fraction T / n of the sample period T
    (``sample_period``) within ``DT_MARGIN`` of the stability limit of the fastest mode, damping
    included (``stability_limit``), at most ``DT_MAX`` and the arm's pin limit."""
    sim = rig.scenario.simulation
    integrator = "Euler" if sim.integrator == "auto" else sim.integrator
    rig.spec.option.integrator = INTEGRATORS[integrator]
    # Without equality constraints (pins, flex edges) the constraints are box constraints on
    # single dofs (a drive's Coulomb friction, joint limits), which projected Gauss-Seidel
    # solves in a sweep or two, cheaper than Newton's factorisation (seed 004 PD: ~1.3x per step)
    rig.spec.option.solver = mujoco.mjtSolver.mjSOL_PGS if rig.model.neq == 0 else mujoco.mjtSolver.mjSOL_NEWTON
    rig.spec.option.disableflags |= idle_stages(rig.model)
    if sim.dt == "auto":
        rig.model.opt.integrator = INTEGRATORS[integrator]
        limit = min(modal_stability_limit(rig, n) for n in rig.links)
        dt_max = min(DT_MAX, DT_MARGIN * limit, rig.arm.timestep_limit or DT_MAX)
        period = sample_period(rig.scenario)
        dt = period / math.ceil(period / dt_max * (1 - 1e-12))
    else:
        dt = sim.dt
        if rig.arm.timestep_limit and dt > rig.arm.timestep_limit * (1 + 1e-9):
            raise rig.arm.error("simulation.dt", f"{dt:g} s softens the pinned tips: at most "
                                f"arm.constraint_timeconst / 2 = {rig.arm.timestep_limit:g} s")
    rig.spec.option.timestep = dt

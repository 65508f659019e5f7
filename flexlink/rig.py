"""Layer 3: build a rig — the compiled MuJoCo model of a scenario: its arm (``flexlink.arms``,
the bench by default) with the links placed on their mounts and bound.

The plane of bending is horizontal (x–y) and gravity (``simulation.gravity``) points along -z,
so it does not load the chain's bending modes; the 3D flex rod sags out of plane under it, which
is why the air-supported LSM scenarios set it to zero.

Building compiles (1) the structure, pinned tips' constraints included, and what the
instruments attach (motors, sites); (2) with modal-damping tendons designed per link from the
linearisation of (1); (3) with the timestep chosen from the stability limit of its one-step
map. A link's dampers are designed on its own system at the reference configuration qpos0:
its dofs and mount joints, every other dof held, pinned tips as exact constraints — in the
coupled arms the LSM's outer link with shoulder and elbow, a 3-PRR link with its revolute and
its tip on the platform, which the other (held) links fix. The tendons are fixed tendons
over those joints, so the damping matrix is constant in joint space: modal at qpos0, and only
approximately so in other configurations or where the other links move too.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction

import mujoco
import numpy as np

from flexlink import cache, modal
from flexlink.arms import Arm
from flexlink.links import DISCRETIZATIONS, Link
from flexlink.registry import ARMS
from flexlink.scenario import Scenario

DT_MARGIN = 0.9  # dt <= DT_MARGIN x the stability limit of semi-implicit Euler (stability_limit)
DT_MAX = 1e-3
SLOW_CLOCKS = 2.0  # an auto dt this many times below what the links allow is warned about
TOP_MODE_DAMPING = 1.0  # zeta of a chain's highest mode (assumed: critical; see _add_modal_dampers)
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
    model: mujoco.MjModel | None  # None while instruments attach (they edit the spec)
    data: mujoco.MjData | None
    links: dict[str, Link]
    mount_joints: dict[str, list[str]] = field(default_factory=dict)
    # what is derived from the compiled model, computed once and shared (the analytic modes of
    # ``link_modes.analytic_modes`` by link and number); ``recompile`` empties it
    derived: dict = field(default_factory=dict, repr=False, compare=False)
    warnings: list[str] = field(default_factory=list)  # e.g. a timestep the sample clocks force far down

    def _free_mount_dofs(self, name: str) -> list[int]:
        """Dofs of the link's mount joints that are free to vibrate: a joint with Coulomb
        friction is held, since vibration torques below the breakaway torque do not turn it
        (Mohamed 2005: the harmonic drive's hub does not rotate in free vibration)."""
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
        self.derived.clear()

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
    the dampers and the timestep are designed for the rig as it will run.

    What the design adds (dampers, integrator, timestep) depends only on the model as it then
    stands and the design inputs: it is kept per model (``flexlink.cache``, keyed by the
    model's MJCF), so a rig built before compiles once, and a pinned tip's anchor once more."""
    config = scenario.arm or ARMS.get("bench").Config()
    arm = ARMS.get(config.kind)(config, scenario.links, name=scenario.name, gravity=scenario.simulation.gravity,
                                source=scenario.source)
    spec = arm.document()
    links: dict[str, Link] = {}
    for name, ls in scenario.links.items():
        links[name] = DISCRETIZATIONS[ls.discretization].from_spec(name, ls, scenario.structure(name))
        arm.place(spec, name, ls, links[name])
    spec = _with_rods(spec, links)
    for link in links.values():
        link.finalize(spec)
    if any(ls.tip.kind == "pinned" for ls in scenario.links.values()):
        arm.pin_tips(spec, _compile(spec, links), links)
    rig = Rig(scenario, arm, spec, None, None, links)
    if attach is not None:
        attach(rig)
    if scenario.simulation.air is not None:
        _still_air(rig)
    digest = _design_key(rig)
    design = cache.lookup("dampers", digest)
    if design is None:
        design = _design(rig)
        cache.store("dampers", digest, design)
    else:
        _apply_design(spec, design)
        rig.warnings = list(design["warnings"])
    rig.recompile()
    rig.mount_joints = {name: arm.mount_joints(rig.model, link) for name, link in links.items()}
    return rig


def _design_key(rig: Rig) -> str:
    """The model's exact MJCF and the design's inputs, with the code that designs."""
    spec, sim = rig.spec, rig.scenario.simulation
    spec.compiler.savecompiled = False
    xml = spec.to_xml()
    spec.compiler.savecompiled = True
    inputs = {"ratios": {name: ls.damping_ratios for name, ls in rig.scenario.links.items()},
              "integrator": sim.integrator, "dt": sim.dt, "period": sample_period(rig.scenario),
              "timestep_limit": rig.arm.timestep_limit, "phase_correction": sim.phase_correction}
    # the designing code: this module, the linearisation, and the links' and the arm's own
    # (dofs, in-plane masks, stiffness damping, mount joints, pins)
    code = {__name__, modal.__name__, "flexlink.lti", "flexlink.links.base", "flexlink.arms.base",
            type(rig.arm).__module__, *(type(link).__module__ for link in rig.links.values())}
    return cache.key(xml, inputs, cache.code_version(*sorted(code)))


def _design(rig: Rig) -> dict:
    """Design the dampers and the integration on the compiled model; return what they changed
    in the spec (``_apply_design`` makes the same edits)."""
    spec, scenario = rig.spec, rig.scenario
    rig.recompile()
    rig.mount_joints = {name: rig.arm.mount_joints(rig.model, link) for name, link in rig.links.items()}
    joints = [j.damping[0] for j in spec.joints]
    armatures = [j.armature for j in spec.joints]
    flexes = [f.damping for f in spec.flexes]
    tendons = len(spec.tendons)
    for name, ls in scenario.links.items():
        if ls.damping_ratios:
            _add_modal_dampers(rig, name, ls.damping_ratios)
    rig.model = _compile(spec, rig.links)
    _choose_integration(rig)
    opt = spec.option
    return {"joints": [[i, j.damping[0]] for i, j in enumerate(spec.joints) if j.damping[0] != joints[i]],
            "armatures": [[i, j.armature] for i, j in enumerate(spec.joints) if j.armature != armatures[i]],
            "warnings": list(rig.warnings),
            "flexes": [[i, f.damping] for i, f in enumerate(spec.flexes) if f.damping != flexes[i]],
            "tendons": [{"name": t.name, "damping": t.damping[0],
                         "wraps": [[w.target.name, w.coef] for w in t.path]} for t in spec.tendons[tendons:]],
            "option": {"integrator": int(opt.integrator), "solver": int(opt.solver),
                       "disableflags": int(opt.disableflags), "timestep": opt.timestep}}


def _apply_design(spec: mujoco.MjSpec, design: dict) -> None:
    joints, flexes = spec.joints, spec.flexes
    for i, damping in design["joints"]:
        joints[i].damping[0] = damping
    for i, armature in design["armatures"]:
        joints[i].armature = armature
    for i, damping in design["flexes"]:
        flexes[i].damping = damping
    for t in design["tendons"]:
        tendon = spec.add_tendon(name=t["name"])
        tendon.damping = [t["damping"], 0.0, 0.0]
        for joint, coef in t["wraps"]:
            tendon.wrap_joint(joint, coef)
    opt = design["option"]
    spec.option.integrator, spec.option.solver = opt["integrator"], opt["solver"]
    spec.option.disableflags, spec.option.timestep = opt["disableflags"], opt["timestep"]


def _with_rods(spec: mujoco.MjSpec, links: dict[str, Link]) -> mujoco.MjSpec:
    """The spec with the flex links' rods, which only MuJoCo's XML parser makes
    (``FlexLink.flexcomp``): the model is written as MJCF, each rod put into its root body
    before the root's child bodies (the order the parser gives the bodies), and read back.
    The only place the rig is MJCF text; without flex links the spec is returned as it is."""
    rods = {link.root_body: link.flexcomp() for link in links.values() if link.flexcomp() is not None}
    if not rods:
        return spec
    spec.compiler.savecompiled = False  # every number as it is in the spec, exactly
    xml = spec.to_xml()
    for root, rod in rods.items():
        opening = re.search(rf'<body name="{re.escape(root)}"[^>]*>', xml)
        end = re.compile(r"\s*(<body\b|</body>)").search(xml, opening.end()).start()
        xml = xml[:end] + rod + xml[end:]
    spec = mujoco.MjSpec.from_string(xml)
    spec.compiler.savecompiled = True
    return spec


def _still_air(rig: Rig) -> None:
    """MuJoCo's fluid forces in the scenario's air (``flexlink.scenario.AirSpec``) on the
    pieces of links with a ``drag_coefficient`` (its inertia-box model, ``ChainLink._drag_box``)
    and on nothing else: every other body gets a massless ellipsoid-model point geom with zero
    coefficients, which turns the inertia-box model off for it (``computation/fluid.rst``).
    That model sizes a body by its inertia, which for the rigs' stand-in bodies means nothing:
    Mohamed 2005's hub (1e-6 kg, 1.34e-3 kg m^2) would be a box 45 m wide and the step diverges."""
    air, spec = rig.scenario.simulation.air, rig.spec
    spec.option.density, spec.option.viscosity = air.density, air.viscosity
    dragged = {rig.links[name].piece_body(j) for name, link in rig.scenario.links.items() if link.drag_coefficient
               for j in range(rig.links[name].elements + 1)}
    for body in spec.bodies[1:]:
        if body.name not in dragged:
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1e-9, 0, 0], mass=0.0, contype=0,
                          conaffinity=0, group=4, fluid_ellipsoid=1, fluid_coefs=[0.0] * 5)


def _add_modal_dampers(rig: Rig, name: str, ratios: list[float]) -> None:
    """Listed modes: exactly the requested ratios; every mode above: stiffness-proportional
    damping continuing from the last listed one, zeta(omega) = zeta_k omega / omega_k, and on a
    chain its highest mode about critically damped.

    The second is Rayleigh damping C_s = beta K with beta = 2 zeta_k / omega_k, realised on the
    link's own elastic dofs (``Link.set_stiffness_damping``; the chain's K is diagonal in its
    hinge angles, so C_s is joint damping beta k_j). Being proportional to K it is diagonal in
    the modes, phi_i^T C_s phi_i = beta omega_i^2, and leaves rigid-body modes undamped. A
    chain's highest mode is a zig-zag of its last pieces that resolves nothing of the beam but
    sets the stable timestep (``stability_limit``): the hinge where it is largest gets joint
    damping d = 2 TOP_MODE_DAMPING omega_n / phi_nj^2 (zeta_n = 1 to first order; MuJoCo's
    Euler integrates it implicitly), capped where the dampers would stop being passive
    (``_top_mode_damper``). The modal tendons then add what the
    listed modes lack, 2 zeta_i omega_i - beta omega_i^2 - d phi_ij^2 (negative where a listed
    mode lies below the line zeta_k omega / omega_k: the sum stays exact); the hinge damper's
    small coupling of the modes, d phi_ij phi_kj, is left."""
    modes, bending = rig.bending_modes(name)
    if len(bending) < len(ratios):
        raise ValueError(f"link {name!r}: only {len(bending)} bending modes for {len(ratios)} damping ratios")
    listed = bending[: len(ratios)]
    beta = 2.0 * ratios[-1] / modes.omega[listed[-1]]
    if beta > 0.0:
        _set_stiffness_damping(rig, name, beta, modes.omega[listed[-1]], listed[-1])
    extra = beta * modes.omega[listed] ** 2
    if rig.links[name].discretization == "chain" and len(bending) > len(ratios):
        target = 2.0 * np.asarray(ratios) * modes.omega[listed]
        extra = extra + _top_mode_damper(rig, name, modes, bending[-1], beta, listed, target)[listed]
    joint_names = [rig.model.joint(rig.model.dof_jntid[d]).name for d in rig.system_dofs(name)]
    for i, (coef, damping) in enumerate(modal.modal_dampers(modes, listed, ratios)):
        tendon = rig.spec.add_tendon(name=f"{name}_mode{i + 1}_damper")
        tendon.damping = [damping - extra[i], 0.0, 0.0]
        for joint, c in zip(joint_names, coef):
            if c != 0.0:
                tendon.wrap_joint(joint, float(c))


def _top_mode_damper(rig: Rig, name: str, modes: modal.ModelModes, top: int, beta: float,
                     listed: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Joint damping d on the hinge j where the chain's highest mode is largest (see
    ``_add_modal_dampers``): d = 2 TOP_MODE_DAMPING omega_n / phi_nj^2, or less where the
    dampers together would not be passive. In the modes the damping matrix is
    beta Omega^2 + d p p^T (p = phi_.j) with the tendons setting the listed diagonal to
    ``target``; it is positive semidefinite for d in [0, d*] (it is affine in d and so at 0),
    and d is capped at d* by bisection (a stiff, coarse chain whose top mode lies far above the
    listed ones). Returns the modal damping d phi_ij^2 of every mode i."""
    j = int(np.argmax(np.abs(modes.shapes[:, top])))
    p = modes.shapes[j]

    def passive(d):
        C = np.diag(beta * modes.omega**2) + d * np.outer(p, p)
        C[listed, listed] = target
        return np.linalg.eigvalsh(C)[0] >= -1e-9 * np.abs(C).max()

    d = 2.0 * TOP_MODE_DAMPING * modes.omega[top] / p[top] ** 2
    if not passive(d):
        lo, hi = 0.0, d
        for _ in range(50):
            lo, hi = ((lo + hi) / 2, hi) if passive((lo + hi) / 2) else (lo, (lo + hi) / 2)
        d = lo
    dof = rig.system_dofs(name)[j]
    rig.spec.joint(rig.model.joint(rig.model.dof_jntid[dof]).name).damping[0] += d
    return d * p**2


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


def euler_map(M: np.ndarray, K: np.ndarray, C: np.ndarray, D: np.ndarray, h: float) -> np.ndarray:
    """One step of MuJoCo's semi-implicit Euler on M q'' + C q' + K q = 0 with the part D of C
    (joint damping) integrated implicitly (``eulerdamp``): v+ = v + h (M + h D)^-1 (-K q - C v),
    q+ = q + h v+, as a matrix on (q, v)."""
    n = len(M)
    A = np.linalg.solve(M + h * D, np.hstack([-K, -C]))  # (q, v) -> acceleration
    v = np.hstack([np.zeros((n, n)), np.eye(n)]) + h * A
    return np.vstack([np.hstack([np.eye(n), np.zeros((n, n))]) + h * v, v])


def stability_limit(M: np.ndarray, K: np.ndarray, C: np.ndarray, D: np.ndarray) -> float:
    """Largest step for which ``euler_map`` keeps every mode bounded (spectral radius 1), by
    bisection from 2 / omega_max, the undamped limit. For one mode x'' + 2 zeta_e omega x' +
    2 zeta_i omega x' + omega^2 x = 0 it is omega h = 2 (sqrt(1 + z^2) + z), z = zeta_i -
    zeta_e (tests/test_timestep_damping.py): implicit damping raises it, explicit damping (the
    tendons) lowers it, and damping that couples the modes (a chain's top-mode hinge damper)
    moves it where no modal formula says."""
    import scipy.linalg

    # on the oscillating modes (omega^2 > 0) only: a rigid mode (a free hub) has nothing to
    # lose, and a direction the linearisation finds statically unstable (the 3-PRR's soft pins
    # seen without their constraint) no step size mends
    omega2, shapes = scipy.linalg.eigh(K, M)
    keep = omega2 > 1e-12 * omega2.max()
    P = shapes[:, keep]
    M, K, C, D = (P.T @ X @ P for X in (M, K, C, D))

    def stable(h):
        return np.max(np.abs(np.linalg.eigvals(euler_map(M, K, C, D, h)))) <= 1.0 + 1e-6

    lo, hi = 0.0, 2.0 / np.sqrt(omega2.max())
    for _ in range(60):  # implicit damping can hold a mode at any step: then 1.5^60 x is "any"
        if not stable(hi):
            break
        lo, hi = hi, 1.5 * hi
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def link_stability_limit(rig: Rig, name: str) -> float:
    """``stability_limit`` of a link's unconstrained system (the soft pins' own dynamics count
    here), its joint damping implicit as MuJoCo's Euler treats it."""
    m = rig.model
    lin = modal.linearise(m, rig.system_dofs(name))
    euler_damp = m.opt.integrator == INTEGRATORS["Euler"] and not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    # all explicit otherwise: RK4 and the implicit integrators are at least as stable
    D = np.diag(m.dof_damping[lin.dofs]) if euler_damp else np.zeros_like(lin.M)
    return stability_limit(lin.M, lin.K, lin.C, D)


def idle_stages(m: mujoco.MjModel) -> int:
    """MuJoCo disable flags for the pipeline stages that cannot act on this model, skipped
    without changing a result (Mohamed 2005's bare chain: ~10 % per step): collision when no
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
    (``sample_period``) within ``DT_MARGIN`` of each link's stability limit, damping included
    (``link_stability_limit``), at most ``DT_MAX`` and the arm's pin limit."""
    sim = rig.scenario.simulation
    integrator = "Euler" if sim.integrator == "auto" else sim.integrator
    rig.spec.option.integrator = INTEGRATORS[integrator]
    # Without equality constraints (pins, flex edges) the constraints are box constraints on
    # single dofs (a drive's Coulomb friction, joint limits), which projected Gauss-Seidel
    # solves in a sweep or two, cheaper than Newton's factorisation (Mohamed 2005 PD: ~1.3x per step)
    rig.spec.option.solver = mujoco.mjtSolver.mjSOL_PGS if rig.model.neq == 0 else mujoco.mjtSolver.mjSOL_NEWTON
    rig.spec.option.disableflags |= idle_stages(rig.model)
    if sim.dt == "auto":
        dt, dt_max = _auto_dt(rig, integrator)
        if sim.phase_correction:  # the armature lowers the top mode: choose again with it
            _correct_phase(rig, integrator, dt)
            rig.model = _compile(rig.spec, rig.links)
            dt, dt_max = _auto_dt(rig, integrator)
        if dt < dt_max / SLOW_CLOCKS:  # only when the clocks' common period is itself that short
            rates = [f"controllers.{name}.rate = {c.rate:g} Hz" for name, c in rig.scenario.controllers.items()]
            rig.warnings.append(
                f"simulation.dt: the sample clocks ({', '.join(rates + [f'simulation.record_rate = {sim.record_rate:g} Hz'])}) "
                f"share a period of only {sample_period(rig.scenario):.3g} s, so the timestep is {dt:.3g} s, "
                f"{dt_max / dt:.0f}x below the {dt_max:.3g} s the links allow: about {dt_max / dt:.0f}x the steps "
                "and wall time; rates whose periods are whole multiples of one step keep it")
    else:
        dt = sim.dt
        if rig.arm.timestep_limit and dt > rig.arm.timestep_limit * (1 + 1e-9):
            raise rig.arm.error("simulation.dt", f"{dt:g} s softens the pinned tips: at most "
                                f"arm.constraint_timeconst / 2 = {rig.arm.timestep_limit:g} s")
    rig.spec.option.timestep = dt
    if sim.phase_correction:
        _correct_phase(rig, integrator, dt)


def _auto_dt(rig: Rig, integrator: str) -> tuple[float, float]:
    """The largest T / n within DT_MARGIN of the links' stability limits, and that bound
    (``_choose_integration``)."""
    rig.model.opt.integrator = INTEGRATORS[integrator]
    limit = min(link_stability_limit(rig, n) for n in rig.links)
    dt_max = min(DT_MAX, DT_MARGIN * limit, rig.arm.timestep_limit or DT_MAX)
    period = sample_period(rig.scenario)
    return period / math.ceil(period / dt_max * (1 - 1e-12)), dt_max


def _correct_phase(rig: Rig, integrator: str, h: float) -> None:
    """Armature h^2 / 12 k_j on every chain hinge: M' = M + (h^2 / 12) K has the modes of (K, M)
    with omega'^2 = omega^2 / (1 + (omega h)^2 / 12), and semi-implicit Euler turns omega' into
    (2 / h) asin(omega' h / 2) = omega (1 + O((omega h)^4)): its frequency error (omega h)^2 / 24,
    which drifts a mode's phase over many cycles, cancels: cos(omega_d h) = 1 - (omega' h)^2 / 2
    agrees with cos(omega h) to O((omega h)^6) (backward error analysis of the Stoermer-Verlet
    step: Hairer, Lubich & Wanner, *Geometric Numerical Integration*, 2006, ch. IX). The step's stability limit rises (omega h < 2 sqrt(1.5)); the dampers, designed
    on M, realise their ratios to (omega h)^2 / 24."""
    if integrator != "Euler":
        raise rig.arm.error("simulation.phase_correction", f"needs the Euler integrator, not {integrator}")
    for name, link in rig.links.items():
        if link.discretization != "chain":
            raise rig.arm.error("simulation.phase_correction", f"link {name!r}: applies to chain links only")
        for j, k in enumerate(link.hinge_stiffness):
            rig.spec.joint(f"{name}_hinge{j}").armature = h**2 / 12.0 * k

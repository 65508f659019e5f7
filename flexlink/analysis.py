"""Model-versus-reference comparison of a rig's bending modes (what ``flexlink modes`` prints).

The reference is always the same system as the model, from an independent method:

* a link whose system (``Rig.system_dofs``: its dofs and free mount joints) has at most one
  joint — clamped, pinned, a hub on a fixed axis, held or locked — is a classical case, and its
  reference is the analytic Euler–Bernoulli solution (``flexlink.analytic``);
* a link carried by a chain of free joints (the LSM's outer link with the shoulder free) has no
  analytic case; its reference is a Hermite finite-element model of the assembly about its
  configuration (``assembly_modes``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import mujoco
import numpy as np
import scipy.linalg

from flexlink import fem
from flexlink.link_modes import analytic_hz as link_analytic_hz, analytic_modes, analytic_root  # noqa: F401 (re-exported)
from flexlink.rig import Rig

REFERENCE_ELEMENTS = 40  # Hermite elements: the first modes converge to ~1e-7 (fourth order)


class ModesError(ValueError):
    """A request the model cannot answer (more modes than it has)."""


def mount_dofs(rig: Rig, name: str) -> list[int]:
    """The free mount joints' dofs of a link's system (those that are not the link's own)."""
    own = set(rig.links[name].dofs.tolist())
    return [int(d) for d in rig.system_dofs(name) if d not in own]


def has_analytic_case(rig: Rig, name: str) -> bool:
    return len(mount_dofs(rig, name)) <= 1


def assembly_modes(rig: Rig, name: str, elements: int = REFERENCE_ELEMENTS) -> np.ndarray:
    """Elastic frequencies [Hz] of a link and the free hinges that carry it, linearised at rest
    at qpos0, from kinetic and strain energy written out by hand (no MuJoCo dynamics):

    q = (theta_j of the free mount hinges, the beam's Hermite dofs with w(0) = w'(0) = 0 in the
    root frame). A point P moves with v = sum_j theta_j' a_j x (P - p_j) (+ w' e_2 on the beam),
    a_j, p_j the hinge's axis and anchor; T = 1/2 q'^T M q' sums int mu |v|^2 dx over the beam,
    the payload (m_t at a_t beyond the tip, turning with the tip slope, I_t - m_t a_t^2 about its
    centre), the arm's rigid bodies (mass, inertia about the axis) and the drives' reflected
    inertia on their joints, and the link's point bodies (mass at x, rotary inertia turning with the
    slope there); V = 1/2 int EI w''^2 dx, EI(x) and mu(x) of the link as built. The rigid parts
    come from the compiled model (they are the arm's definition), the beam and payload from the
    scenario."""
    model, link, spec = rig.model, rig.links[name], rig.scenario.links[name]
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    joints = [int(model.dof_jntid[d]) for d in mount_dofs(rig, name)]
    if spec.tip.kind == "pinned" or any(model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE for j in joints):
        raise ModesError(f"link {name!r}: no assembly reference for pinned tips or slide joints")
    beam = link.beam
    fe = (fem.HermiteBeam(beam.length, beam.EI, beam.mu, elements) if beam.uniform else
          fem.HermiteBeam(beam.length, beam.ei_at, beam.mu_at, elements, tuple(beam.breaks())))
    nj, nw = len(joints), fe.ndof - 2  # the root node is clamped to the root frame
    axes, anchors = data.xaxis[joints], data.xanchor[joints]
    R = data.xmat[link.root_id].reshape(3, 3)
    origin, e1, e2 = data.xpos[link.root_id], R[:, 0], R[:, 1]

    def rigid_rows(points: np.ndarray, moved: np.ndarray) -> np.ndarray:
        """Velocity Jacobians (points, 3, nj + nw) of points carried by the hinges ``moved``."""
        J = np.zeros((len(points), 3, nj + nw))
        for k in range(nj):
            if moved[k]:
                J[:, :, k] = np.cross(axes[k], points - anchors[k])
        return J

    M, K = np.zeros((nj + nw, nj + nw)), np.zeros((nj + nw, nj + nw))
    every = np.ones(nj, bool)
    x, weight = fe.quadrature()
    N, dN, ddN = (rows[:, 2:] for rows in fe.interpolation(x))
    J = rigid_rows(origin + x[:, None] * e1, every)
    J[:, :, nj:] += N[:, None, :] * e2[None, :, None]
    M += np.einsum("p,pai,paj->ij", beam.mu_at(x) * weight, J, J)
    K[nj:, nj:] = fe.stiffness()[2:, 2:]
    for body in beam.bodies:  # point bodies: mass at x, rotary inertia with the slope there
        Nb, dNb, _ = (rows[:, 2:] for rows in fe.interpolation(body.x))
        Jb = rigid_rows((origin + body.x * e1)[None], every)[0]
        Jb[:, nj:] += np.outer(e2, Nb[0])
        spin = np.concatenate([axes @ axes[0], dNb[0]])
        M += body.mass * Jb.T @ Jb + body.inertia * np.outer(spin, spin)
    if spec.tip.kind == "body":
        m, a, inertia = spec.tip.mass, spec.tip.offset, spec.tip.inertia
        Nt, dNt, _ = (rows[:, 2:] for rows in fe.interpolation(beam.length))
        Jc = rigid_rows((origin + (beam.length + a) * e1)[None], every)[0]
        Jc[:, nj:] += np.outer(e2, Nt[0] + a * dNt[0])
        spin = np.concatenate([axes @ axes[0], dNt[0]])  # the hinges are parallel (planar)
        M += m * Jc.T @ Jc + (inertia - m * a**2) * np.outer(spin, spin)
    beam_bodies = _subtree(model, link.root_id)
    for b in range(1, model.nbody):
        carried = np.array([_descends(model, b, model.jnt_bodyid[j]) for j in joints], bool)
        if b in beam_bodies or not carried.any():
            continue
        Jb = rigid_rows(data.xipos[b][None], carried)[0]
        spin = np.zeros(nj + nw)
        spin[:nj] = carried * (axes @ axes[0])
        Rb = data.ximat[b].reshape(3, 3)
        izz = axes[0] @ Rb @ np.diag(model.body_inertia[b]) @ Rb.T @ axes[0]
        M += model.body_mass[b] * Jb.T @ Jb + izz * np.outer(spin, spin)
    for k, j in enumerate(joints):
        M[k, k] += model.dof_armature[model.jnt_dofadr[j]]
        K[k, k] += model.jnt_stiffness[j]
    w2 = scipy.linalg.eigh(K, M, eigvals_only=True)
    omega = np.sqrt(np.clip(w2, 0.0, None))
    return omega[omega > 1e-6 * omega.max()] / (2 * np.pi)


def _subtree(model: mujoco.MjModel, root: int) -> set[int]:
    return {b for b in range(model.nbody) if _descends(model, b, root)}


def _descends(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    """Whether ``body`` is ``ancestor`` or below it."""
    while body > 0 and body != ancestor:
        body = model.body_parentid[body]
    return body == ancestor


@dataclass(frozen=True)
class ModeTable:
    """A link's first in-plane bending modes: the model's frequency [Hz] and realised modal
    damping ratio beside the reference (see the module docstring) and the % error between them.
    ``analytic_hz`` is None where the link has no analytic case."""

    discretization: str
    elements: int
    analytic_case: str
    reference: str
    model_hz: tuple[float, ...]
    reference_hz: tuple[float, ...]
    analytic_hz: tuple[float, ...] | None
    error_pct: tuple[float, ...]
    damping_ratio: tuple[float, ...]
    requested_damping_ratio: tuple[float, ...]


@dataclass(frozen=True)
class ModesReport:
    """Every link's ``ModeTable`` with the integration settings they hold for."""

    scenario: str
    timestep: float
    integrator: str
    links: dict[str, ModeTable]

    def to_json(self) -> str:
        """The report as indented JSON (what ``flexlink modes --json`` prints)."""
        return json.dumps(asdict(self), indent=2)


def mode_table(rig: Rig, name: str, n: int | None = None) -> ModeTable:
    """First n in-plane bending modes of a link, model vs reference. More modes than the model
    has raise ``ModesError``."""
    spec = rig.scenario.links[name]
    n = n or spec.modes
    modes, bending = rig.bending_modes(name)
    if n > len(bending):
        raise ModesError(f"n = {n}: link {name!r} ({spec.discretization}, {rig.links[name].elements} elements) "
                         f"has {len(bending)} in-plane bending modes; ask for at most {len(bending)}")
    idx = bending[:n]
    model_hz = modes.hz[idx]
    analytic_hz = None
    if has_analytic_case(rig, name):
        analytic_hz = link_analytic_hz(rig, name, n)
        case = f"{analytic_root(rig, name)[1]}, {spec.tip.kind} tip"
        reference, reference_hz = f"analytic Euler-Bernoulli: {case}", analytic_hz
    else:
        joints = [rig.model.joint(rig.model.dof_jntid[d]).name for d in mount_dofs(rig, name)]
        case = f"none: the link is carried by {len(joints)} free joints ({', '.join(joints)})"
        reference_hz = assembly_modes(rig, name)[:n]
        reference = f"Hermite FE of the assembly about its configuration ({REFERENCE_ELEMENTS} elements)"
    return ModeTable(
        discretization=spec.discretization,
        elements=rig.links[name].elements,
        analytic_case=case,
        reference=reference,
        model_hz=tuple(model_hz.tolist()),
        reference_hz=tuple(reference_hz.tolist()),
        analytic_hz=None if analytic_hz is None else tuple(analytic_hz.tolist()),
        error_pct=tuple((100.0 * (model_hz / reference_hz - 1.0)).tolist()),
        damping_ratio=tuple(modes.damping_ratio[idx].tolist()),
        requested_damping_ratio=tuple(spec.damping_ratios[:n]),
    )


def modes_report(rig: Rig, n: int | None = None) -> ModesReport:
    """Every link's ``mode_table`` (n modes each, or each link's own ``modes``)."""
    return ModesReport(rig.scenario.name, float(rig.model.opt.timestep), rig.integrator,
                       {name: mode_table(rig, name, n) for name in rig.links})

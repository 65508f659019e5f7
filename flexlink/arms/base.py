"""The arm protocol: rigid parts with named mount bodies, and the placing of links on them.

An arm kind reads its rigid parts (bases, drives, rotors, sliders, platforms) from its file
in ``models/`` and applies its ``[arm]`` parameters to them. A *mount* is a body of
that file; a link's ``mount`` key names it and the link's root goes on the mount's frame:

* a ``clamped`` root is fixed to a mount that has no joint of its own (a clamp);
* a ``hub`` or ``pinned`` root needs a *rotor* mount: a body turning on one hinge about its z
  axis. The rotor takes its inertia about the axis, I_h, from the root (the hub's mass sits
  on the axis and is carried by the arm's parts) and the link's root lies at x = a_h on the
  rotor's x axis; a ``locked`` hub loses the hinge.

So the link's ``root`` (and ``tip``) declare the end conditions the analytic column of
``flexlink modes`` uses, and are also what the model is built from. A ``pinned`` tip is a
``connect`` equality between the link's probe site at x = L and an anchor site placed where
the tip is at the reference configuration, on the arm's tip anchor body (the ground, or a
parallel robot's platform). Modal analyses of a link take its dofs and its *mount joints*, the joints between
the world and its root except those the arm holds (``held``); pinned tips enter as
constraints (``flexlink.modal``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, ClassVar

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from flexlink.links import Link
from flexlink.links.base import digits, set_inertial
from flexlink.errors import ScenarioError, keyed
from flexlink.scenario import LinkSpec

MODELS = Path(__file__).resolve().parents[2] / "models"
TINY_INERTIA = 1e-9
ROTOR_MASS = 1e-6  # kg: a rotor's mass sits on its axis; the arm's parts carry it
# Hard impedance for pinned tips: under a load the residual is about (1 - d) tc^2 / m_eff per
# newton (MuJoCo's soft constraints, d = 0.9999), and the constraint's own dynamics run at
# about 1 / tc, above the link modes; tc is the arm's ``constraint_timeconst``.
PIN_SOLIMP = [0.9999, 0.9999, 0.001, 0.5, 2.0]


def planar_inertial(body: mujoco.MjsBody, mass: float, pos, izz: float) -> None:
    """The inertial of a part that turns only about z (I_zz); the other two moments never act
    and are set equal to it, which keeps the triangle inequality."""
    set_inertial(body, mass, pos, [izz] * 3)


def quat_z(angle: float) -> list[float]:
    """Quaternion of a rotation by ``angle`` [rad] about z."""
    return digits([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


class ArmConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: str
    # s: reference time constant of the pinned-tip constraints; the timestep is kept <= tc / 2
    constraint_timeconst: Annotated[float, Field(gt=0)] = 1e-4


class Arm:
    """An arm kind. Subclasses name their ``model`` file, ``mounts`` and ``held`` joints, and
    override ``configure`` (parameters onto the parts) and ``tip_anchor`` where needed."""

    Config: ClassVar[type[ArmConfig]] = ArmConfig
    kind: ClassVar[str] = ""
    model: ClassVar[str | None] = None  # a file in models/, or an absolute path (third-party arms)
    mounts: ClassVar[tuple[str, ...]] = ()
    held: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config: ArmConfig, links: dict[str, LinkSpec], *, name: str, gravity, source: str):
        """``links``: the scenario's link specs by name; ``name`` and ``gravity`` go into the
        MJCF; ``source`` (the scenario file) into error messages."""
        self.config = config
        self.links = links
        self.name, self.gravity, self.source = name, gravity, source
        self.pins: list[tuple[str, str]] = []  # (tip site, anchor site) of each pinned tip

    def error(self, key: str, message: str) -> ScenarioError:
        return keyed(self.source, key, message)

    # ---- the rigid parts ------------------------------------------------------------------
    def document(self) -> mujoco.MjSpec:
        """The model with the arm's parts, its parameters applied."""
        spec = mujoco.MjSpec.from_file(str(MODELS / self.model)) if self.model is not None else mujoco.MjSpec()
        spec.modelname = self.name
        spec.comment = ""  # the parts file's own, which would open an exported rig
        spec.compiler.degree = False
        spec.compiler.autolimits = True
        spec.option.gravity = digits(self.gravity)
        self.configure(spec)
        return spec

    def configure(self, spec: mujoco.MjSpec) -> None:
        """Apply the arm's parameters to its parts (default: none)."""

    # ---- links on mounts ------------------------------------------------------------------
    def carried(self) -> dict[str, str]:
        """Mount -> the link on it; every link names a mount of the arm, each mount at most once."""
        out: dict[str, str] = {}
        mounts = ", ".join(self.mounts)
        for name, spec in self.links.items():
            key = f"links.{name}.mount"
            if spec.mount is None:
                raise self.error(key, f"a {self.kind} arm needs a mount (mounts: {mounts})")
            if spec.mount not in self.mounts:
                raise self.error(key, f"no mount {spec.mount!r} on a {self.kind} arm (mounts: {mounts})")
            if spec.mount in out:
                raise self.error(key, f"mount {spec.mount!r} already carries link {out[spec.mount]!r}")
            out[spec.mount] = name
        return out

    def mount(self, model: mujoco.MjSpec, name: str, spec: LinkSpec) -> tuple[mujoco.MjsBody, tuple]:
        """The mount body of link ``name`` and the root's origin in it."""
        self.carried()
        return model.body(spec.mount), (0.0, 0.0, 0.0)

    def place(self, model: mujoco.MjSpec, name: str, spec: LinkSpec, link: Link) -> None:
        """Put the link's root body on its mount (see the module docstring), with its payload."""
        body, origin = self.mount(model, name, spec)
        root = spec.root
        joints = body.joints
        payload = (spec.tip.mass, spec.tip.offset, spec.tip.inertia) if spec.tip.kind == "body" else None
        if root.kind == "clamped":
            if joints:
                raise self.error(f"links.{name}.root", f"mount {spec.mount!r} turns on a joint; a clamped root "
                                 "needs a fixed mount (give the root as a hub)")
            pos = origin
        else:
            if len(joints) != 1 or joints[0].type != mujoco.mjtJoint.mjJNT_HINGE:
                raise self.error(f"links.{name}.root", f"a {root.kind} root needs a rotor mount (one hinge)")
            inertia = max(root.inertia if root.kind == "hub" else 0.0, TINY_INERTIA)
            planar_inertial(body, ROTOR_MASS, (0.0, 0.0, 0.0), inertia)
            if root.kind == "hub" and root.locked:
                model.delete(joints[0])
            pos = np.add(origin, (root.offset if root.kind == "hub" else 0.0, 0.0, 0.0))
        link.build(model, body, pos, payload)

    def mount_joints(self, model: mujoco.MjModel, link: Link) -> list[str]:
        """Names of the joints between the world and the link's root body, world first, less
        ``held`` (the root body's own joints, a compliant clamp, are the link's)."""
        names = []
        body = model.body_parentid[model.body(link.root_body).id]
        while body > 0:
            adr, num = model.body_jntadr[body], model.body_jntnum[body]
            names = [model.joint(j).name for j in range(adr, adr + num)] + names
            body = model.body_parentid[body]
        return [j for j in names if j not in self.held]

    # ---- pinned tips ----------------------------------------------------------------------
    def tip_anchor(self, name: str) -> str:
        """The body a pinned tip of link ``name`` is held to (default: the ground)."""
        return "world"

    def pin_tips(self, spec: mujoco.MjSpec, model: mujoco.MjModel, links: dict[str, Link]) -> None:
        """A connect equality for each pinned tip, anchored where the tip is at qpos0."""
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)  # flex vertex positions need more than mj_kinematics
        for name, link in links.items():
            if self.links[name].tip.kind != "pinned":
                continue
            anchor = f"{name}_tip_anchor"
            try:
                probes = link.attach_probe(spec, link.beam.length, f"{name}_tip_pin")
            except NotImplementedError as exc:
                raise self.error(f"links.{name}.tip", f"a pinned tip needs a site at x = L: {exc}") from None
            tip = probes[0].site  # x = L is a node of every discretization: one site, weight 1
            R = data.xmat[link.root_id].reshape(3, 3)
            world = data.xpos[link.root_id] + R @ link.centerline(data)[1][-1]
            body = model.body(self.tip_anchor(name)).id
            local = data.xmat[body].reshape(3, 3).T @ (world - data.xpos[body])
            parent = spec.worldbody if body == 0 else spec.body(model.body(body).name)
            parent.add_site(name=anchor, pos=local.tolist())
            spec.add_equality(name=f"{name}_tip_pin", type=mujoco.mjtEq.mjEQ_CONNECT,
                              objtype=mujoco.mjtObj.mjOBJ_SITE, name1=tip, name2=anchor,
                              solref=[self.config.constraint_timeconst, 1.0], solimp=PIN_SOLIMP)
            self.pins.append((tip, anchor))

    def pin_jacobian(self, model: mujoco.MjModel, dofs: np.ndarray) -> np.ndarray | None:
        """Jacobian on ``dofs`` of the pinned tips' position residuals at qpos0 (None: no pins)."""
        if not self.pins:
            return None
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        rows = []
        for tip, anchor in self.pins:
            jac = []
            for site in (tip, anchor):
                J = np.zeros((3, model.nv))
                mujoco.mj_jacSite(model, data, J, None, model.site(site).id)
                jac.append(J)
            rows.append((jac[0] - jac[1])[:, dofs])
        return np.vstack(rows)

    @property
    def timestep_limit(self) -> float | None:
        """Largest timestep that keeps the pin constraints as stiff as requested (MuJoCo
        raises a time constant below 2 dt to 2 dt)."""
        return self.config.constraint_timeconst / 2.0 if self.pins else None

"""Layer 3, beside the rig: the analytic Euler–Bernoulli modes of a built rig's link.

Each link is projected on the analytic modes of its classical case (``flexlink.analytic``) as
the rig mounts it: the modal coordinates q_i of the ``modal_coordinate`` sensor, the modal
filters and controllers, the estimators' states and the recording's ``modal/q<i>`` all use
this one basis, and ``flexlink.analysis`` compares the model's modes with it.
"""

from __future__ import annotations

import numpy as np

from flexlink import analytic
from flexlink.rig import Rig


def analytic_root(rig: Rig, name: str) -> tuple[analytic.End, str]:
    """The root end the analytic solution uses, and its label: the declared one, with the
    reflected inertia of a drive on the hub's own joint (the last mount joint; a shoulder's
    drive does not turn the elbow) added to a hub, and a root that friction holds locked
    (``Rig.mount_state``)."""
    spec = rig.scenario.links[name]
    root = spec.root
    end = root.end()
    if spec.root_spring is not None:
        end = analytic.Spring(spec.root_spring.stiffness, spec.root_spring.translational_stiffness)
        return end, "compliant clamp"
    held = rig.mount_state(name)[0]
    if isinstance(end, analytic.Hub):
        joints = rig.mount_joints[name]
        joint = rig.model.joint(joints[-1]) if joints else None
        armature = float(rig.model.dof_armature[joint.dofadr[0]]) if joint is not None else 0.0
        stiffness = float(rig.model.jnt_stiffness[joint.id]) if joint is not None else 0.0
        if stiffness > 0.0:  # a compliant drive (its motor side held by friction): the hub on its spring
            own_held = bool(rig.model.dof_frictionloss[joint.dofadr[0]])
            end = analytic.Hub(end.inertia + armature, end.offset, end.locked or own_held, stiffness)
            return end, f"hub root on the drive's spring{' (held by friction)' if own_held else ''}"
        end = analytic.Hub(end.inertia + armature, end.offset, end.locked or held)
    elif isinstance(end, analytic.Pinned) and held:
        end = analytic.Clamped()
    return end, f"{root.kind} root{' (held by friction)' if held else ''}"


def analytic_modes(rig: Rig, name: str, n: int | None = None) -> analytic.Modes:
    """The first ``n`` (default: the link's ``modes``) analytic modes of link ``name``, with the
    root of ``analytic_root`` and the declared tip, on the link's bare uniform beam: the modal
    basis, computed once per compiled rig and shared (``Rig.derived``) by the metrics, the
    recording, the sensors and the controllers. Segments, point masses and bonded transducers
    are not in it (on such a link the basis is near the built link's modes, not exactly them;
    ``analytic_hz`` has their frequencies)."""
    spec = rig.scenario.links[name]
    key = ("analytic_modes", name, n or spec.modes)
    if key not in rig.derived:
        rig.derived[key] = analytic.modes(spec.bare_beam(), analytic_root(rig, name)[0], spec.tip.end(),
                                          n or spec.modes)
    return rig.derived[key]


def analytic_hz(rig: Rig, name: str, n: int | None = None) -> np.ndarray:
    """The first ``n`` natural frequencies [Hz] of link ``name`` as built (``Link.beam``:
    segments, point masses, transducers), its root and tip as in ``analytic_modes``: the
    classical solution on a uniform beam, the transfer-matrix one otherwise."""
    spec, beam = rig.scenario.links[name], rig.links[name].beam
    root, tip, n = analytic_root(rig, name)[0], spec.tip.end(), n or spec.modes
    return analytic.modes(beam, root, tip, n).hz if beam.uniform else analytic.stepped_hz(beam, root, tip, n)

"""Layer 3, beside the rig: the analytic Euler–Bernoulli modes of a built rig's link.

Each link is projected on the analytic modes of its classical case (``flexlink.analytic``) as
the rig mounts it: the modal coordinates q_i of the ``modal_coordinate`` sensor, the modal
filters and controllers, the estimators' states and the recording's ``modal/q<i>`` all use
this one basis, and ``flexlink.analysis`` compares the model's modes with it.
"""

from __future__ import annotations

from flexlink import analytic
from flexlink.rig import Rig


def analytic_root(rig: Rig, name: str) -> tuple[analytic.End, str]:
    """The root end the analytic solution uses, and its label: the declared one, with the
    reflected inertia of a drive on the hub's own joint (the last mount joint; a shoulder's
    drive does not turn the elbow) added to a hub, and a root that friction holds locked
    (``Rig.mount_state``)."""
    root = rig.scenario.links[name].root
    end = root.end()
    held = rig.mount_state(name)[0]
    if isinstance(end, analytic.Hub):
        joints = rig.mount_joints[name]
        armature = float(rig.model.dof_armature[rig.model.joint(joints[-1]).dofadr[0]]) if joints else 0.0
        end = analytic.Hub(end.inertia + armature, end.offset, end.locked or held)
    elif isinstance(end, analytic.Pinned) and held:
        end = analytic.Clamped()
    return end, f"{root.kind} root{' (held by friction)' if held else ''}"


def analytic_modes(rig: Rig, name: str, n: int | None = None) -> analytic.Modes:
    """The first ``n`` (default: the link's ``modes``) analytic modes of link ``name``, with the
    root of ``analytic_root`` and the declared tip; computed once per compiled rig and shared
    (``Rig.derived``) by the metrics, the recording, the sensors and the controllers."""
    spec = rig.scenario.links[name]
    key = ("analytic_modes", name, n or spec.modes)
    if key not in rig.derived:
        rig.derived[key] = analytic.modes(spec.beam(), analytic_root(rig, name)[0], spec.tip.end(), n or spec.modes)
    return rig.derived[key]

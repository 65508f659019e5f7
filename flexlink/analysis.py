"""Model-versus-analytic comparison of a rig's bending modes (what ``flexlink modes`` prints)."""

from __future__ import annotations

from flexlink import analytic
from flexlink.rig import Rig


def analytic_root(rig: Rig, name: str) -> tuple[analytic.End, str]:
    """The root end the analytic solution uses, and its label: the declared one, with a drive's
    reflected inertia added to a hub and a root that friction holds locked (``Rig.mount_state``)."""
    root = rig.scenario.links[name].root
    end = root.end()
    held, armature = rig.mount_state(name)
    if isinstance(end, analytic.Hub):
        end = analytic.Hub(end.inertia + armature, end.offset, end.locked or held)
    elif isinstance(end, analytic.Pinned) and held:
        end = analytic.Clamped()
    return end, f"{root.kind} root{' (held by friction)' if held else ''}"


def analytic_modes(rig: Rig, name: str, n: int | None = None) -> analytic.Modes:
    spec = rig.scenario.links[name]
    return analytic.modes(spec.beam(), analytic_root(rig, name)[0], spec.tip.end(), n or spec.modes)


def mode_table(rig: Rig, name: str, n: int | None = None) -> dict:
    """First n in-plane bending modes of a link: model vs analytic frequency, % error, and the
    realised modal damping ratio of the model. The analytic case is the one the link declares
    (``analytic_case``): exact on the bench, the closest classical case in an arm (e.g. the
    LSM's outer link with the shoulder free)."""
    spec = rig.scenario.links[name]
    n = n or spec.modes
    modes, bending = rig.bending_modes(name)
    idx = bending[:n]
    exact = analytic_modes(rig, name, n).hz
    model_hz = modes.hz[idx]
    return {
        "discretization": spec.discretization,
        "analytic_case": f"{analytic_root(rig, name)[1]}, {spec.tip.kind} tip",
        "elements": rig.links[name].elements,
        "model_hz": model_hz.tolist(),
        "analytic_hz": exact[: len(idx)].tolist(),
        "error_pct": (100.0 * (model_hz / exact[: len(idx)] - 1.0)).tolist(),
        "damping_ratio": modes.damping_ratio[idx].tolist(),
        "requested_damping_ratio": list(spec.damping_ratios[: len(idx)]),
    }


def modes_report(rig: Rig, n: int | None = None) -> dict:
    return {
        "scenario": rig.scenario.name,
        "timestep": float(rig.model.opt.timestep),
        "integrator": rig.integrator,
        "links": {name: mode_table(rig, name, n) for name in rig.links},
    }


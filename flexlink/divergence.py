"""Divergence: a run whose numbers blew up stops with one line instead of going on.

MuJoCo checks qpos, qvel and qacc after every step; on a NaN, an Inf or a value above 1e10
(``mjMAXVAL``) it issues a warning (``mjWARN_BADQPOS``/``BADQVEL``/``BADQACC``, with the dof),
resets the state to qpos0 and carries on, so a diverged run would end with finite, meaningless
metrics. ``Watch`` takes MuJoCo's warnings while the loop steps (so none ends up in
``MUJOCO_LOG.TXT``, MuJoCo's default sink) and the loop raises ``DivergenceError`` at the first
instability, naming the time, the dof, its joint and link, the dt in use and the auto dt.
"""

from __future__ import annotations

import re
import warnings

import mujoco

from flexlink.scenario import ScenarioError

UNSTABLE = re.compile(r"Nan, Inf or huge value in (\w+) at DOF (\d+)\. The simulation is unstable\. Time = ([-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?)")


class DivergenceError(Exception):
    """A run that diverged; the message is one line (``file: simulation.dt: ...``)."""


class Watch:
    """MuJoCo's warnings while in the block (``with Watch() as w``): ``w.messages``; the
    previous handler is put back on exit."""

    def __init__(self):
        self.messages: list[str] = []

    def __enter__(self) -> Watch:
        self._previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self.messages.append)
        return self

    def __exit__(self, *exc) -> None:
        mujoco.set_mju_user_warning(self._previous)


def check(exp, messages: list[str], t: float) -> None:
    """Raise ``DivergenceError`` if one of MuJoCo's ``messages`` (cleared here) reports an
    instability; pass the others on as Python warnings. ``t``: the end of the steps taken."""
    unstable = [m for m in messages if UNSTABLE.search(m)]
    for other in (m for m in messages if not UNSTABLE.search(m)):
        warnings.warn(f"MuJoCo: {other}", RuntimeWarning, stacklevel=4)  # the caller of Experiment.advance
    messages.clear()
    if unstable:
        raise DivergenceError(describe(exp, unstable[0], t))


def describe(exp, message: str, t_fallback: float) -> str:
    """The one-line report of a divergence from MuJoCo's warning ``message``."""
    rig, model = exp.rig, exp.rig.model
    found = UNSTABLE.search(message)
    where, t = "", t_fallback
    if found:
        quantity, dof, t = found.group(1).lower(), int(found.group(2)), float(found.group(3))
        joint = model.joint(model.dof_jntid[dof]).name
        link = next((n for n, lk in rig.links.items() if dof in set(lk.dofs.tolist())), None)
        where = f" ({quantity} of dof {dof}, joint {joint!r}" + (f" of link {link!r})" if link else ")")
    sim = exp.scenario.simulation
    line = (f"{exp.scenario.source}: simulation.dt: the simulation diverged at t = {t:.6g} s{where} with "
            f"dt = {model.opt.timestep:g} s ({rig.integrator})")
    try:
        auto = type(exp)(exp.scenario.model_copy(update={"simulation": sim.model_copy(update={"dt": "auto"})}))
    except (ScenarioError, ValueError):
        return line
    return f"{line}; dt = \"auto\" gives {auto.dt:g} s"

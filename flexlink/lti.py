"""Design-time tool beside the loop: the rig as a linear time-invariant system.

``differentiate`` is flexlink's one linearisation of MuJoCo (``flexlink.modal``'s mass,
stiffness and damping matrices, the strain loop's sensor rows and ``linearize`` call it, each
with its own finite-difference step), ``modes`` its one map from poles to natural frequency and
damping ratio.

``linearize`` differentiates MuJoCo's forward dynamics by central differences about an
operating point (qpos0 at rest, or a given configuration): the state is
x = [dq (tangent space, nv), v (nv), act (na: e.g. a motor's current-loop filter)], with
dx/dt = [v, qacc(x, u), act_dot(x, u)] from ``mj_forward`` (passive springs, modal-damping
tendons, actuator dynamics, soft constraints included). Inputs are actuator commands of any
kind: each actuator's own ``apply`` turns the command into ``ctrl`` or ``qfrc_applied``
(motors, joint forces, piezo patches, exciters), so B is d(dx/dt)/du through it. Outputs are
sensor channels: the transducer (``Sensor.measure_linear``: an encoder without its counts) is
differentiated, then the electrical chain's gain and its analogue high- and low-pass
prototypes are put in series as LTI parts. Offset, noise, saturation and ADC quantisation are
left out (they are not linear), and so is Coulomb friction (joint frictionloss is switched off
while differentiating, as in ``flexlink.modal``).

The functions take an ``Experiment`` or the ``Plant`` a controller's ``design`` gets (its
rig and bound instruments: they read ``rig``, ``sensors``, ``actuators`` and ``channels``).

``reduce`` (balanced truncation, ``control.balred``; the rigid-body and any unstable part are
kept) and ``discretize`` (zero-order hold at a controller rate, as the loop holds commands)
work on the result; ``summary`` gives poles, damping and DC gain for the ``flexlink lti``
command.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING

import mujoco
import numpy as np

if TYPE_CHECKING:
    import control

Reader = Callable[[mujoco.MjData], np.ndarray]
STEP = 1e-6  # central-difference step in states (rad, m, rad/s, m/s) and commands
FRICTIONLESS = int(mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS)
MARGINAL = 1e-6  # Re(pole) > -MARGINAL |pole|: not asymptotically stable (balred keeps it)
RIGID_HZ = 1e-4  # poles below this are rigid-body ones (differentiation leaves them at ~1e-6 Hz)


class LinearizationError(ValueError):
    """An input, output or state that the experiment does not have."""


def operating_point(experiment, state=None) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, qvel) of the operating point: qpos0 at rest, with ``state`` either a mapping
    {joint name: displacement from qpos0 [rad or m]} (hinge and slide joints; e.g. the LSM's
    ``{"elbow": -20 deg}``) or a (qpos, qvel) pair."""
    model = experiment.rig.model
    qpos, qvel = model.qpos0.copy(), np.zeros(model.nv)
    if state is None:
        return qpos, qvel
    if isinstance(state, Mapping):
        for joint, value in state.items():
            try:
                j = model.joint(joint)
            except KeyError:
                raise LinearizationError(f"state: no joint {joint!r}") from None
            if int(j.type[0]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                raise LinearizationError(f"state: joint {joint!r} is not a hinge or slide")
            qpos[j.qposadr[0]] += float(value)
        return qpos, qvel
    qpos, qvel = (np.asarray(a, dtype=float).copy() for a in state)
    if qpos.shape != (model.nq,) or qvel.shape != (model.nv,):
        raise LinearizationError(f"state: qpos needs {model.nq} and qvel {model.nv} values")
    return qpos, qvel


def state_names(model: mujoco.MjModel) -> list[str]:
    """Labels of x: ``q:<joint>[k]``, ``v:<joint>[k]``, ``act:<actuator>``."""
    dof = []
    for i in range(model.nv):
        j = model.dof_jntid[i]
        name = model.joint(j).name or f"joint{j}"
        first = model.jnt_dofadr[j]
        count = sum(model.dof_jntid == j)
        dof.append(name if count == 1 else f"{name}[{i - first}]")
    act = [model.actuator(int(np.flatnonzero(model.actuator_actadr == a)[0])).name or f"act{a}"
           for a in range(model.na)]
    return [f"q:{n}" for n in dof] + [f"v:{n}" for n in dof] + [f"act:{n}" for n in act]


def differentiate(model: mujoco.MjModel, read: Reader, step: float, dofs: Sequence[int] | None = None,
                  point: tuple[np.ndarray, np.ndarray] | None = None, inputs: int = 0,
                  apply: Callable[[mujoco.MjData, np.ndarray], None] | None = None,
                  disable: int = FRICTIONLESS) -> tuple[np.ndarray, np.ndarray]:
    """The one linearisation of MuJoCo: (d read / dx, d read / du) by central differences of
    ``step`` about ``point`` = (qpos, qvel) (default qpos0 at rest), ``read(data)`` a vector
    after ``mj_forward``. x = [dq (tangent space, ``mj_integratePos``), v] on ``dofs``
    (default: every dof, then the actuator activations act); u the ``inputs`` commands that
    ``apply(data, u)`` turns into forces on the state's frames (after a first ``mj_forward``).
    The MuJoCo ``disable`` flags are set while differentiating (default: joint Coulomb
    friction, which has no linearisation)."""
    nv, na = model.nv, model.na
    qpos0, qvel0 = (model.qpos0.copy(), np.zeros(nv)) if point is None else point
    nx = 2 * nv + na
    index = np.arange(nx) if dofs is None else np.concatenate([dofs, nv + np.asarray(dofs, dtype=int)])
    data = mujoco.MjData(model)

    def evaluate(dx: np.ndarray, u: np.ndarray) -> np.ndarray:
        data.qpos[:] = qpos0
        mujoco.mj_integratePos(model, data.qpos, dx[:nv], 1.0)
        data.qvel[:] = qvel0 + dx[nv : 2 * nv]
        data.act[:] = dx[2 * nv :]
        data.ctrl[:] = 0.0
        if apply is not None:
            mujoco.mj_forward(model, data)  # frames of the state, for actuators that act at sites
            apply(data, u)
        mujoco.mj_forward(model, data)
        return np.array(read(data), dtype=float)

    def columns(n: int, perturb) -> np.ndarray:
        out = [(perturb(k, step) - perturb(k, -step)) / (2 * step) for k in range(n)]
        return np.column_stack(out) if out else np.zeros((width, 0))

    flags = model.opt.disableflags
    model.opt.disableflags = flags | disable
    try:
        x0, u0 = np.zeros(nx), np.zeros(inputs)
        width = len(evaluate(x0, u0))
        J_x = columns(len(index), lambda k, s: evaluate(x0 + s * np.eye(nx)[index[k]], u0))
        J_u = columns(inputs, lambda k, s: evaluate(x0, u0 + s * np.eye(inputs)[k]))
    finally:
        model.opt.disableflags = flags
    return J_x, J_u


def jacobians(experiment, inputs: Sequence[str], readers: Sequence[Reader], state=None,
              step: float = STEP) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of dx/dt = f(x, u), y = h(x, u) about the operating point, by central
    differences (``differentiate``, with warm starts off); ``readers`` map the MuJoCo data to
    output values (one float or array each, concatenated). Commands of actuators not in
    ``inputs`` are held at zero."""
    model = experiment.rig.model
    acts = list(experiment.actuators.values())
    index = {name: i for i, name in enumerate(experiment.actuators)}
    for name in inputs:
        if name not in index:
            raise LinearizationError(f"inputs: no actuator {name!r} (actuators: {', '.join(index) or 'none'})")
    cols = [index[name] for name in inputs]
    point = operating_point(experiment, state)
    qfrc = np.zeros(model.nv)
    commands = np.zeros(len(acts))

    def apply(data: mujoco.MjData, u: np.ndarray) -> None:
        commands[:] = 0.0
        commands[cols] = u
        qfrc[:] = 0.0
        for act, command in zip(acts, commands):
            act.apply(data, float(command), qfrc)
        data.qfrc_applied[:] = qfrc

    def read(data: mujoco.MjData) -> np.ndarray:
        y = [np.atleast_1d(np.asarray(r(data), dtype=float)) for r in readers]
        return np.concatenate([data.qvel, data.qacc, data.act_dot, *y])

    F, G = differentiate(model, read, step, point=point, inputs=len(cols), apply=apply,
                         disable=FRICTIONLESS | mujoco.mjtDisableBit.mjDSBL_WARMSTART)
    nx = 2 * model.nv + model.na
    return F[:nx], G[:nx], F[nx:], G[nx:]


def modes(poles, dt: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(natural frequency [Hz], damping ratio) of each pole s, in the given order:
    |s| / (2 pi) and -Re(s) / |s| (1 for a pole at 0); with ``dt``, poles z of a discrete
    system, mapped back by s = ln(z) / dt. For s^2 + 2 zeta omega s + omega^2 the pair
    -zeta omega +- j omega sqrt(1 - zeta^2) gives (omega / 2 pi, zeta). One pole is taken in
    scalar arithmetic (numpy's vectorised |s| can differ from it in the last bit)."""
    s = np.asarray(poles, dtype=complex)
    if dt is not None:
        s = np.log(s) / dt
    wn = np.abs(s) if s.ndim else np.asarray(abs(complex(s)))
    zeta = np.divide(-s.real, wn, out=np.ones_like(wn), where=wn > 0)
    return wn / (2 * np.pi), zeta


def output_filter(chain) -> control.TransferFunction:
    """The LTI part of an electrical chain: gain x s / (s + w_h) x w_l / (s + w_l) (the
    analogue prototypes of ``electrical._FirstOrder``)."""
    import control  # python-control loads with the first LTI model, not with the rig

    tf = control.tf([chain.gain], [1.0])
    if chain.highpass_hz is not None:
        wh = 2 * np.pi * chain.highpass_hz
        tf = tf * control.tf([1.0, 0.0], [1.0, wh])
    if chain.lowpass_hz is not None:
        wl = 2 * np.pi * chain.lowpass_hz
        tf = tf * control.tf([wl], [1.0, wl])
    return tf


def channel(experiment, name: str):
    """(sensor, index) of a sensor channel of the experiment."""
    for sensor in experiment.sensors.values():
        names = sensor.channel_names()
        if name in names:
            return sensor, names.index(name)
    raise LinearizationError(f"outputs: no sensor channel {name!r} (channels: {', '.join(experiment.channels)})")


def linearize(experiment, inputs: Sequence[str], outputs: Sequence[str], state=None) -> control.StateSpace:
    """The rig between actuator commands ``inputs`` and sensor channels ``outputs`` about qpos0
    at rest (or ``state``, see ``operating_point``), as a continuous-time ``control.StateSpace``
    with labelled inputs, outputs and states; the electrical chains' gain and filters in series
    (see the module docstring for what is left out). Open loop: the experiment's controllers
    are not part of it (close loops on the result with python-control). python-control forbids
    '.' in signal names: a channel ``tip.y`` (an accelerometer's axis) is labelled ``tip_y``."""
    import control

    if not inputs or not outputs:
        raise LinearizationError("give at least one input and one output")
    readers = []
    for name in outputs:
        sensor, k = channel(experiment, name)
        readers.append(lambda data, s=sensor, k=k: np.atleast_1d(s.measure_linear(data))[k])
    A, B, C, D = jacobians(experiment, inputs, readers, state)
    names = state_names(experiment.rig.model)
    labels = [o.replace(".", "_") for o in outputs]
    plant = control.ss(A, B, C, D, inputs=list(inputs), outputs=[f"{o}:transducer" for o in labels],
                       states=names)
    filters = [output_filter(channel(experiment, o)[0].chain_config()) for o in outputs]
    chain = control.ss(control.append(*[control.ss(f) for f in filters]))
    filter_states = [f"{o}:filter{i}" for o, f in zip(labels, filters) for i in range(control.ss(f).nstates)]
    A2, B2, C2, D2 = chain.A, chain.B, chain.C, chain.D
    # series: chain after plant, states [plant, filters]
    n, m = plant.nstates, chain.nstates
    A_s = np.block([[A, np.zeros((n, m))], [B2 @ C, A2]])
    B_s = np.vstack([B, B2 @ D])
    C_s = np.hstack([D2 @ C, C2])
    D_s = D2 @ D
    return control.ss(A_s, B_s, C_s, D_s, inputs=list(inputs), outputs=labels, states=names + filter_states)


def reduce(sys: control.StateSpace, order: int) -> control.StateSpace:
    """Balanced truncation to ``order`` states (``control.balred``, Hsu & Hou's treatment of the
    unstable part). Modes that are not asymptotically stable -- the rigid-body modes, whose
    poles at 0 differentiation leaves at +-1e-8 or so, and elastic modes without damping -- are
    kept whole, so ``order`` must be at least their number (give the modes to remove damping
    ratios); labels of inputs and outputs are kept. The Hankel singular values depend on the
    outputs' units (rad, m, V): scale channels comparably before reducing a mixed set; and
    truncation keeps the fit at high frequency, not the DC gain."""
    import control

    poles = sys.poles()
    marginal = int(np.sum(poles.real > -MARGINAL * np.maximum(np.abs(poles), 1.0)))
    if not marginal <= order <= sys.nstates:
        raise LinearizationError(
            f"order {order}: must lie in {marginal}..{sys.nstates}; the {marginal} states of rigid-body and "
            f"undamped modes are kept (give the modes to remove damping ratios)")
    if order == sys.nstates:
        return sys
    red = control.balred(sys, order)
    return control.ss(red.A, red.B, red.C, red.D, inputs=sys.input_labels, outputs=sys.output_labels)


def discretize(sys: control.StateSpace, rate: float) -> control.StateSpace:
    """Zero-order-hold equivalent at ``rate`` [Hz]: exact for commands held between samples,
    as the loop holds them."""
    import control

    if not rate > 0:
        raise LinearizationError(f"rate must be > 0, got {rate}")
    return control.sample_system(sys, 1.0 / rate, method="zoh")


def summary(sys: control.StateSpace) -> dict:
    """Poles [Hz] (natural frequencies, ascending, one per complex pair; a discrete system's
    mapped back by s = ln(z) / T), their damping ratios, and the DC gain: the response at 1e-4
    of the slowest nonzero pole's frequency, "inf" where it still grows as the frequency falls
    (an input that reaches an output through a rigid-body integrator)."""
    poles = sys.poles()
    if sys.isdtime(strict=True):
        poles = np.log(poles.astype(complex)) / sys.dt
    keep = poles[poles.imag >= 0]  # one of each conjugate pair
    keep = keep[np.argsort(np.abs(keep), kind="stable")]
    hz, zeta = modes(keep)
    wn = np.abs(keep)
    nonzero = wn[wn > RIGID_HZ * 2 * np.pi]
    w_low = 1e-4 * (nonzero.min() if len(nonzero) else 1.0)
    g, g10 = (response(sys, w) for w in (w_low, w_low / 10))
    rigid = np.abs(g10) > 5.0 * np.abs(g)
    dc = [["inf" if r else float(v.real) for v, r in zip(row, rrow)] for row, rrow in zip(g, rigid)]
    out = {
        "inputs": list(sys.input_labels),
        "outputs": list(sys.output_labels),
        "states": sys.nstates,
        "poles_hz": hz.tolist(),
        "damping": zeta.tolist(),
        "dc_gain": dc,
    }
    if sys.isdtime(strict=True):
        out["rate"] = 1.0 / sys.dt
    return out


def response(sys: control.StateSpace, w: float) -> np.ndarray:
    """Frequency response (outputs x inputs) at w [rad/s], continuous or discrete."""
    x = np.exp(1j * w * sys.dt) if sys.isdtime(strict=True) else 1j * w
    return np.atleast_2d(sys(x))


def model(experiment, inputs, outputs, state=None, order: int | None = None,
          rate: float | None = None) -> control.StateSpace:
    """``linearize``, then ``reduce`` to ``order`` states and ``discretize`` at ``rate`` where
    given (what ``flexlink lti`` reports)."""
    sys = linearize(experiment, inputs, outputs, state)
    if order is not None:
        sys = reduce(sys, order)
    if rate is not None:
        sys = discretize(sys, rate)
    return sys


def _per(out: str, inp: str) -> str:
    """A gain's unit, out per inp: "m/V", "rad/(N m)"."""
    return f"{out}/({inp})" if " " in inp else f"{out}/{inp}"


def bode_figure(sys: control.StateSpace, hz: tuple[float, float] | None = None, units: dict[str, str] | None = None):
    """A matplotlib figure with the Bode plot of every input-output pair, over ``hz`` (default:
    a decade below the slowest to a decade above the fastest elastic pole, at most 10 kHz); the
    magnitude in dB re 1 output unit per input unit, each pair labelled with its ``units`` (by
    input and output name)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if hz is None:
        poles = np.array(summary(sys)["poles_hz"])
        poles = poles[poles > RIGID_HZ]
        hz = (0.1 * poles.min(), min(10.0 * poles.max(), 1e4)) if len(poles) else (0.1, 100.0)
        if sys.isdtime(strict=True):
            hz = (hz[0], min(hz[1], 0.5 / sys.dt))
    w = 2 * np.pi * np.logspace(np.log10(hz[0]), np.log10(hz[1]), 800)
    g = np.stack([response(sys, wk) for wk in w])  # (freq, outputs, inputs)
    fig, (mag, phase) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    for i, out in enumerate(sys.output_labels):
        for j, inp in enumerate(sys.input_labels):
            label = f"{inp} -> {out}" + (f" [{_per(units.get(out, '?'), units.get(inp, '?'))}]" if units else "")
            mag.semilogx(w / (2 * np.pi), 20 * np.log10(np.abs(g[:, i, j]) + 1e-300), label=label)
            phase.semilogx(w / (2 * np.pi), np.degrees(np.angle(g[:, i, j])))
    mag.set_ylabel("magnitude [dB re 1 output/input unit]")
    phase.set_ylabel("phase [deg]")
    phase.set_xlabel("frequency [Hz]")
    mag.legend(fontsize="small")
    for ax in (mag, phase):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig

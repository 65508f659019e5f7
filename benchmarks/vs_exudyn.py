"""flexlink against Exudyn on Mohamed 2005's beam (issue 9): accuracy and speed side by side.

The beam of scenarios/seed004_clamped_chain.toml (spring steel 0.5 m x 1 mm x 20 mm, clamped),
released from the static deflection under a transverse tip force of 5 mm, free vibration for
``--duration`` simulated seconds. flexlink: the rigid-element chain (clamp closure, and uniform
hinges for comparison) stepped by bare ``mj_step`` at its automatic timestep, and Mohamed 2005's
PD experiment (scenarios/seed004_single_link_pd_chain.toml with all its instruments) through
``Experiment.run``. Exudyn (the optional ``bench`` extra): 2D ANCF cable elements
(``ObjectANCFCable2D``, cubic Hermite, EI and EA of the beam), generalised-alpha
(spectral radius 0.9, modified Newton, tolerances 1e-6 / 1e-8), ``SolveDynamic`` with no output.

Accuracy of the experiment's signals: the PD run of each configuration against a converged
reference (80 uniform elements, dt = 5e-6 s) over the scenario's 4 s, RMS error of the hub angle
and the three strain gauges relative to the reference's RMS.

Error: the largest |model / analytic - 1| of the first three bending frequencies (each model's
own eigenvalues; the Euler-Bernoulli analytic ones of ``flexlink modes``), and for information the
integrator's own frequency shift of mode 3 at its timestep (semi-implicit Euler:
omega_d = (2 / h) asin(omega h / 2); generalised-alpha: from its one-step map). Speed: real-time
factor (simulated s per wall s), best of ``--repeat`` interleaved repetitions. The ratios compare
the best real-time factor among configurations within 0.5 % error.

Scaling: cost per simulated second of the bare chain against its element count, and of the
arms' experiments (bench, rotary, LSM two-link, 3-PRR) against their dof count, with the
log-log slopes.

    python benchmarks/vs_exudyn.py [--duration 4] [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from flexlink import modal, rig as rig_mod, scenario
from flexlink.analysis import mode_table
from flexlink.loop import Experiment

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
BENCH = SCENARIOS / "seed004_clamped_chain.toml"
PD = SCENARIOS / "seed004_single_link_pd_chain.toml"
TIP_DEFLECTION = 5e-3  # m, static, before release
TOLERANCE_PCT = 0.5
CHAIN = [(n, True) for n in (6, 7, 8, 10, 14, 20)] + [(n, False) for n in (17, 20)]
PD_ELEMENTS = (7, 8, 10, 14, 20)
EXUDYN = [(n, dt) for n in (4, 6, 8) for dt in (1e-3, 5e-4)]
ARMS = {"bench (1 link)": "seed004_clamped_chain", "rotary (seed 004 PD)": "seed004_single_link_pd_chain",
        "LSM two-link": "seed002_lsm_two_link_pd_chain", "3-PRR (3 links)": "seed000_3prr_circle_chain"}


def euler_shift(omega: float, h: float) -> float:
    """Relative frequency error of semi-implicit Euler on an undamped mode."""
    return (2.0 / h) * math.asin(omega * h / 2.0) / omega - 1.0


def alpha_shift(omega: float, h: float, rho: float = 0.9) -> float:
    """Relative frequency error of Chung-Hulbert generalised-alpha (spectral radius rho) on an
    undamped mode: the phase of the eigenvalues of its one-step map on (x, v, a)."""
    am, af = (2 * rho - 1) / (rho + 1), rho / (rho + 1)
    gamma, beta = 0.5 - am + af, 0.25 * (1 - am + af) ** 2
    w2 = omega**2
    # (1 - am) a+ + am a + w2 ((1 - af) x+ + af x) = 0 with Newmark updates of x+, v+
    A = np.array([[1.0, 0.0, -beta * h**2], [0.0, 1.0, -gamma * h], [w2 * (1 - af), 0.0, 1 - am]])
    B = np.array([[1.0, h, (0.5 - beta) * h**2], [0.0, 1.0, (1 - gamma) * h], [-w2 * af, 0.0, -am]])
    lam = np.linalg.eigvals(np.linalg.solve(A, B))
    oscillatory = lam[np.abs(lam.imag) > 1e-12]  # the third, real root is the spurious one
    return float(np.max(np.abs(np.angle(oscillatory)))) / (omega * h) - 1.0


def errors(model_hz, error_pct, dt, shift) -> dict:
    """The model's modal error and, with the integrator's frequency shift at dt, the error of the
    frequencies the time stepping realises."""
    shifts = [100 * shift(2 * math.pi * f, dt) for f in model_hz]
    total = [100 * ((1 + e / 100) * (1 + s / 100) - 1) for e, s in zip(error_pct, shifts)]
    return {"error_pct": [float(e) for e in error_pct], "integrator_shift_pct": shifts, "discrete_error_pct": total}


# ---- flexlink ---------------------------------------------------------------------------------
def chain_rig(n: int, closure: bool, overrides=()) -> rig_mod.Rig:
    return rig_mod.build(scenario.load(BENCH, [f"links.beam.elements={n}", f"links.beam.clamp_closure={str(closure).lower()}",
                                               *overrides]))


def release_from_tip_load(r: rig_mod.Rig) -> mujoco.MjData:
    """State at rest in the static deflection under a tip force (K q = J^T F)."""
    m, link = r.model, r.links["beam"]
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    tip = m.site("beam_tip")
    EI, L = link.beam.EI, link.beam.length
    force = 3 * EI * TIP_DEFLECTION / L**3
    qfrc = np.zeros(m.nv)
    mujoco.mj_applyFT(m, d, np.array([0.0, force, 0.0]), np.zeros(3), d.site_xpos[tip.id], tip.bodyid[0], qfrc)
    d.qpos[m.jnt_qposadr[m.dof_jntid[link.dofs]]] += np.linalg.solve(modal.linearise(m, link.dofs).K, qfrc[link.dofs])
    return d


def flexlink_bare(n, closure, duration):
    r = chain_rig(n, closure)
    table = mode_table(r, "beam", 3)
    m, dt = r.model, r.model.opt.timestep
    steps = round(duration / dt)

    def timed():
        d = release_from_tip_load(r)
        start = time.perf_counter()
        mujoco.mj_step(m, d, nstep=steps)
        return time.perf_counter() - start

    row = {"elements": n, "clamp_closure": closure, "dt": dt, "nv": m.nv} | errors(table.model_hz, table.error_pct, dt, euler_shift)
    return row, timed


def flexlink_experiment(n, duration):
    exp = Experiment.from_file(PD, [f"links.beam.elements={n}"])
    table = mode_table(exp.rig, "beam", 3)
    row = {"elements": n, "dt": exp.dt, "nv": exp.rig.model.nv} | errors(table.model_hz, table.error_pct, exp.dt, euler_shift)

    def timed():
        start = time.perf_counter()
        exp.run(duration=duration)
        return time.perf_counter() - start

    return row, timed


# ---- Exudyn -----------------------------------------------------------------------------------
def exudyn_cantilever(n: int, dt: float, duration: float):
    _, _, hz, solve = exudyn_released(n, dt, duration)
    exact = _clamped_free_hz()
    row = {"elements": n, "dt": dt} | errors(hz, 100 * (hz / exact - 1), dt, alpha_shift)
    return row, solve


def exudyn_released(n: int, dt: float, duration: float, ratios=(), sensors=None):
    """The clamped cable of n elements at rest in the static deflection under the tip load, the
    load removed, set up for ``duration`` s at dt: (mbs, elements, first three Hz, solve), where
    solve() runs ``SolveDynamic`` and returns its wall time. ``sensors(mbs, elements)`` adds
    sensors before assembly. ``ratios`` (modal damping ratios of the first modes) damp it as
    flexlink's chain is damped (``rig._add_modal_dampers``): every mode stiffness-proportionally
    with beta = 2 zeta_k / omega_k, as the cable's bending damping beta EI (no axial damping),
    and the listed modes exactly by a damping matrix sum_i c_i (M v_i) (M v_i)^T
    (``ObjectGenericODE2`` on the cable's nodes; v_i M-normalised, c_i = 2 zeta_i omega_i -
    beta omega_i^2), the cable's own modes at the reference configuration."""
    import exudyn as exu
    import exudyn.beams as beams
    from exudyn.itemInterface import LoadForceVector, MarkerNodePosition, ObjectANCFCable2D, ObjectGenericODE2

    beam = scenario.load(BENCH).links["beam"].beam()
    EI, mu, L = beam.EI, beam.mu, beam.length
    EA = beam.material.young * beam.section.area
    settings = exu.SimulationSettings()

    def system(bending_damping=0.0, damper=None):
        SC = exu.SystemContainer()
        mbs = SC.AddSystem()
        cable = ObjectANCFCable2D(physicsMassPerLength=mu, physicsBendingStiffness=EI, physicsAxialStiffness=EA,
                                  physicsBendingDamping=bending_damping)
        items = beams.GenerateBeamElementsAlongLine(mbs, [0, 0, 0], [L, 0, 0], n, cable, groundConstraintsStart=[1, 1, 1, 1])
        if damper is not None:
            zero = np.zeros_like(damper)
            mbs.AddObject(ObjectGenericODE2(nodeNumbers=items["nodes"], massMatrix=zero, stiffnessMatrix=zero,
                                            dampingMatrix=damper))
        tip = mbs.AddMarker(MarkerNodePosition(nodeNumber=items["nodes"][-1]))
        load = mbs.AddLoad(LoadForceVector(markerNumber=tip, loadVector=[0, 3 * EI * TIP_DEFLECTION / L**3, 0]))
        if sensors is not None:
            sensors(mbs, items["elements"])
        mbs.Assemble()
        return SC, mbs, items, load

    def eigen(mbs):
        ev, vectors = mbs.ComputeODE2Eigenvalues(simulationSettings=settings, useSparseSolver=False,
                                                 ignoreAlgebraicEquations=False, computeComplexEigenvalues=False)
        keep = np.abs(ev) > 1e-6
        order = np.argsort(np.abs(ev[keep]))
        return np.sqrt(np.abs(ev[keep][order])), vectors[:, keep][:, order]

    SC, mbs, items, load = system()
    omega, vectors = eigen(mbs)
    hz = omega[:3] / (2 * np.pi)
    if len(ratios):
        k = len(ratios)
        beta = 2 * ratios[-1] / omega[k - 1]
        M = mbs.ComputeLinearizedSystem(settings)[0]
        Mv = M @ vectors[:, :k]
        Mv /= np.sqrt(np.einsum("ik,ik->k", vectors[:, :k], Mv))
        c = 2 * np.asarray(ratios) * omega[:k] - beta * omega[:k] ** 2
        SC, mbs, items, load = system(beta * EI, (Mv * c) @ Mv.T)
    settings.solution.file.write = False
    settings.show.computationTime = False
    settings.show.statistics = False
    settings.timeIntegration.verboseMode = 0
    settings.staticSolver.verboseMode = 0
    mbs.SolveStatic(settings)
    mbs.systemData.SetODE2Coordinates(mbs.systemData.GetODE2Coordinates(), exu.ConfigurationType.Initial)
    mbs.SetLoadParameter(load, "loadVector", [0, 0, 0])
    settings.timeIntegration.endTime = duration
    settings.timeIntegration.numberOfSteps = round(duration / dt)
    settings.timeIntegration.generalizedAlpha.spectralRadius = 0.9
    # assumed: Newton tolerances 1e-6 / 1e-8; with the defaults (1e-8 / 1e-10) the residual of
    # the axial stiffness (EA / EI = 2.4e8) never meets them and the step size collapses to 1e-7 s
    settings.timeIntegration.newton.relativeTolerance = 1e-6
    settings.timeIntegration.newton.absoluteTolerance = 1e-8

    def solve():
        start = time.perf_counter()
        mbs.SolveDynamic(settings)
        return time.perf_counter() - start

    solve.system, solve.settings = SC, settings  # the container keeps mbs alive
    return mbs, items["elements"], hz, solve


def _clamped_free_hz() -> np.ndarray:
    r = chain_rig(4, True)
    from flexlink.analysis import analytic_modes
    return analytic_modes(r, "beam", 3).hz


# ---- accuracy of the experiment's signals ------------------------------------------------------
SIGNALS = ("sensors/hub_angle", "sensors/gauge_045", "sensors/gauge_180", "sensors/gauge_320")


def signal_accuracy(elements) -> dict:
    reference = Experiment.from_file(PD, ["links.beam.elements=80", "links.beam.clamp_closure=false",
                                          "simulation.dt=5e-6"]).run()
    rows = []
    for n in elements:
        result = Experiment.from_file(PD, [f"links.beam.elements={n}"]).run()
        rms = {key.split("/")[1]: float(100 * np.sqrt(np.mean((np.asarray(result[key]) - reference[key]) ** 2)
                                                     / np.mean(np.asarray(reference[key]) ** 2))) for key in SIGNALS}
        rows.append({"elements": n, "rms_error_pct": rms})
    return {"reference": "80 uniform elements, dt 5e-6 s", "rows": rows}


# ---- scaling ----------------------------------------------------------------------------------
def slope(x, y) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def scaling(duration: float, repeat: int) -> dict:
    """Cost per simulated second (wall s / s) of the bare clamped chain vs its elements, and per
    physics step (us) vs elements at a fixed dt; of each arm's experiment vs its dofs."""
    elements = (5, 10, 20, 40)
    rows = []
    for n in elements:
        row, timed = flexlink_bare(n, True, duration)
        r = chain_rig(n, True)
        d = release_from_tip_load(r)
        r.model.opt.timestep = 1e-5
        t0 = time.perf_counter()
        mujoco.mj_step(r.model, d, nstep=20000)
        per_step = (time.perf_counter() - t0) / 20000
        cost = min(timed() for _ in range(repeat)) / duration
        rows.append({"elements": n, "dt": row["dt"], "cost_per_sim_s": cost, "us_per_step": 1e6 * per_step})
    arms = []
    for label, name in ARMS.items():
        exp = Experiment.from_file(SCENARIOS / f"{name}.toml")
        short = min(duration, 1.0)
        wall = min(_timed_run(exp, short) for _ in range(repeat))
        arms.append({"arm": label, "scenario": name, "nv": exp.rig.model.nv, "dt": exp.dt,
                     "cost_per_sim_s": wall / short, "us_per_step": 1e6 * wall / round(short / exp.dt)})
    return {"elements": rows,
            "slope_cost_vs_elements": slope([r["elements"] for r in rows], [r["cost_per_sim_s"] for r in rows]),
            "slope_step_vs_elements": slope([r["elements"] for r in rows], [r["us_per_step"] for r in rows]),
            "arms": arms,
            "slope_step_vs_nv": slope([a["nv"] for a in arms], [a["us_per_step"] for a in arms])}


def _timed_run(exp: Experiment, duration: float) -> float:
    start = time.perf_counter()
    exp.run(duration=duration)
    return time.perf_counter() - start


# ---- main -------------------------------------------------------------------------------------
def best(rows, key="error_pct"):
    ok = [r for r in rows if max(abs(e) for e in r[key]) <= TOLERANCE_PCT]
    return max(ok, key=lambda r: r["rtf"]) if ok else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="simulated seconds per timing")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", action="store_true", help="print the results as JSON only")
    args = parser.parse_args()
    try:
        import exudyn  # noqa: F401
    except ImportError:
        sys.exit("benchmarks/vs_exudyn.py: needs Exudyn: pip install -e '.[bench]'")

    cases = {"flexlink_bare": [flexlink_bare(n, c, args.duration) for n, c in CHAIN],
             "flexlink_experiment": [flexlink_experiment(n, args.duration) for n in PD_ELEMENTS],
             "exudyn": [exudyn_cantilever(n, dt, args.duration) for n, dt in EXUDYN]}
    walls = {key: [[] for _ in rows] for key, rows in cases.items()}
    for _ in range(args.repeat):  # interleaved: a change of machine load hits every configuration
        for key, rows in cases.items():
            for k, (_, timed) in enumerate(rows):
                walls[key][k].append(timed())
    out = {}
    for key, rows in cases.items():
        out[key] = []
        for (row, _), w in zip(rows, walls[key]):
            out[key].append(row | {"wall_s": min(w), "rtf": args.duration / min(w)})
    b_bare, b_exp, b_exu = best(out["flexlink_bare"]), best(out["flexlink_experiment"]), best(out["exudyn"])
    d_bare, d_exp, d_exu = (best(out[k], "discrete_error_pct") for k in ("flexlink_bare", "flexlink_experiment", "exudyn"))
    result = {
        "bare_ratio": b_bare["rtf"] / b_exu["rtf"],
        "experiment_ratio": b_exp["rtf"] / b_exu["rtf"],
        # the same with the integrators' frequency shifts counted in the 0.5 %
        "bare_ratio_discrete": d_bare["rtf"] / d_exu["rtf"],
        "experiment_ratio_discrete": d_exp["rtf"] / d_exu["rtf"],
        "flexlink": {"bare": out["flexlink_bare"], "experiment": out["flexlink_experiment"],
                     "best_bare": b_bare, "best_experiment": b_exp},
        "exudyn": {"rows": out["exudyn"], "best": b_exu, "version": exudyn.__version__},
        "signals": signal_accuracy(PD_ELEMENTS),
        "scaling": scaling(args.duration, args.repeat),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "mujoco": mujoco.__version__, "duration": args.duration, "repeat": args.repeat,
    }
    if args.json:
        print(json.dumps(result, indent=1))
        return
    _print(result)


def _print(res: dict) -> None:
    def errs(r, key="error_pct"):
        return " ".join(f"{e:+.3f}" for e in r[key])
    print(f"{'model':36s} {'dt [s]':>9s} {'error modes 1-3 [%]':>24s} {'with integrator [%]':>24s} {'RTF':>7s}")
    for r in res["flexlink"]["bare"]:
        name = f"flexlink chain {r['elements']} {'closure' if r['clamp_closure'] else 'uniform'} (bare)"
        print(f"{name:36s} {r['dt']:9.3g} {errs(r):>24s} {errs(r, 'discrete_error_pct'):>24s} {r['rtf']:7.1f}")
    for r in res["flexlink"]["experiment"]:
        name = f"flexlink PD experiment, {r['elements']} el."
        print(f"{name:36s} {r['dt']:9.3g} {errs(r):>24s} {errs(r, 'discrete_error_pct'):>24s} {r['rtf']:7.1f}")
    for r in res["exudyn"]["rows"]:
        name = f"Exudyn ANCF cable 2D, {r['elements']} el."
        print(f"{name:36s} {r['dt']:9.3g} {errs(r):>24s} {errs(r, 'discrete_error_pct'):>24s} {r['rtf']:7.1f}")
    print(f"bare_ratio {res['bare_ratio']:.2f}, experiment_ratio {res['experiment_ratio']:.2f} "
          f"(best real-time factor within {TOLERANCE_PCT} % on modes 1-3); with the integrators' "
          f"shifts counted: {res['bare_ratio_discrete']:.2f}, {res['experiment_ratio_discrete']:.2f}")
    print(f"\nPD experiment signals vs {res['signals']['reference']}, RMS error over 4 s [%]:")
    for r in res["signals"]["rows"]:
        print(f"  {r['elements']:3d} elements  " + "  ".join(f"{k} {v:.3f}" for k, v in r["rms_error_pct"].items()))
    s = res["scaling"]
    print("\ncost per simulated second of the bare clamped chain (auto dt) and per step (dt 1e-5):")
    for r in s["elements"]:
        print(f"  {r['elements']:3d} elements  dt {r['dt']:9.3g}  {r['cost_per_sim_s'] * 1e3:8.2f} ms/s  {r['us_per_step']:6.2f} us/step")
    print(f"  log-log slope: cost per simulated s {s['slope_cost_vs_elements']:.2f}, per step {s['slope_step_vs_elements']:.2f}")
    print("experiments (Experiment.run, auto dt):")
    for a in s["arms"]:
        print(f"  {a['arm']:24s} nv {a['nv']:3d}  dt {a['dt']:9.3g}  {a['cost_per_sim_s'] * 1e3:8.1f} ms/s  {a['us_per_step']:6.2f} us/step")
    print(f"  log-log slope of the cost per step vs nv: {s['slope_step_vs_nv']:.2f}")
    print(f"(run {res['date']}, MuJoCo {res['mujoco']}, Exudyn {res['exudyn']['version']})")


if __name__ == "__main__":
    main()

"""The PNG figures label both axes with units, and the ARX figure shows the measurement."""

import matplotlib
import numpy as np
import pytest
from conftest import SCENARIOS

from flexlink import identification, metrics
from flexlink.loop import Experiment

matplotlib.use("Agg")


@pytest.fixture
def figures(monkeypatch):
    """The figures the plotting functions save, kept open for inspection."""
    import matplotlib.figure

    kept = []
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, *a, **k: kept.append(fig))
    return kept


def test_metric_units_follow_the_statistic_and_the_instrument():
    """Times in s, overshoot in %, spectral peaks in Hz; a channel's statistics in its sensor's
    unit (Mohamed 2005's accelerometer with K_a = 1: m/s^2), a command's in its actuator's."""
    units = metrics.units(Experiment.from_file(SCENARIOS / "seed004_single_link_pd_chain.toml"))
    assert units["sensors/tip_accel.y"] == "m/s^2" and units["actuators/drive"] == "N m"
    assert units["controllers/hub_pd/drive"] == "N m"
    cases = {"step.hub_pd.rise_time": "s", "step.hub_pd.overshoot_pct": "%", "vibration.gauge_045.peaks_hz": "Hz",
             "vibration.tip_accel.y.residual_rms": "m/s^2", "effort.drive.rms": "N m", "vibration.gauge_045.rms": "V",
             "peak(sensors/tip_accel.y, 3-4 s)": "m/s^2", "attenuation(rms(sensors/gauge_045), 0-1 -> 2-3 s)": "%",
             "dominant_peak(sensors/gauge_045, 1 of the 3 highest PSD peaks)": "Hz", "made.up": ""}
    assert {name: metrics.metric_unit(name, units) for name in cases} == cases


def test_arx_figure_labels_its_axes_and_draws_the_measurement_over_the_fit(figures, tmp_path):
    """A second-order resonator at 50 Hz identified exactly (ARX(2, 2) of its own output): the
    fit equals the measurement, so the measured line must be drawn above the fit to be seen."""
    dt, f, zeta = 1e-3, 50.0, 0.02
    r, w = np.exp(-zeta * 2 * np.pi * f * dt), 2 * np.pi * f * dt * np.sqrt(1 - zeta**2)
    model = identification.ARX(np.array([1.0, -2 * r * np.cos(w), r * r]), np.array([1e-3, 5e-4]), 1, dt)
    u = np.random.default_rng(0).standard_normal(4000)
    y = model.simulate(u)
    found = identification.identify(u, y, dt, 2, 2)
    assert found.fit_pct > 99.9 and found.resonances_hz == pytest.approx([f], rel=1e-3)
    identification.plot(found, u, y, tmp_path / "arx.png", "mfc2", "V")
    (ax,) = figures[0].axes
    assert ax.get_xlabel() == "frequency [Hz]" and ax.get_ylabel() == "|DFT of mfc2| [V]"
    lines = {line.get_label(): line for line in ax.get_lines() if not line.get_label().startswith("_")}
    measured, fit = lines["measured"], next(v for k, v in lines.items() if k.startswith("ARX"))
    assert measured.get_zorder() > fit.get_zorder() and fit.get_alpha() < 1 and fit.get_linewidth() > measured.get_linewidth()


def test_bode_figure_gives_each_pair_its_units(figures):
    import control

    from flexlink import lti

    sys = control.ss([[0, 1], [-(2 * np.pi * 10) ** 2, -1]], [[0], [1]], [[1, 0]], [[0]], inputs=["drive"], outputs=["tip"])
    fig = lti.bode_figure(sys, units={"drive": "N m", "tip": "m"})
    mag, phase = fig.axes
    assert "dB" in mag.get_ylabel() and phase.get_ylabel() == "phase [deg]" and phase.get_xlabel() == "frequency [Hz]"
    assert [t.get_text() for t in mag.get_legend().get_texts()] == ["drive -> tip [m/(N m)]"]


def test_sweep_figure_labels_metric_and_parameter_with_units(figures, tmp_path):
    """The results table carries its metric columns' units (from the sweep's scenario: Mohamed
    2005's accelerometer in m/s^2, times in s), the figure reads them back."""
    from flexlink import sweep

    spec = sweep.load(SCENARIOS.parent / "sweeps" / "seed004_robustness.toml")
    units = sweep.column_units(spec)
    metric = "peak(sensors/tip_accel.y, 3-4 s)"
    assert units[metric] == "m/s^2" and units["step.hub_pd.settling_time"] == "s"
    param = "controllers.hub_pd.reference.cutoff_hz"
    rows = [{"index": i, "status": "ok", "variant": "zvdd", param: x, metric: 10.0 * x} for i, x in enumerate((1.0, 2.0))]
    table = tmp_path / "s.parquet"
    written = sweep.Table(table, sweep.rows_table([], ["index", "status", "variant", param, metric]), units)
    for r in rows:
        written.add(r)
    written.write()
    assert sweep.table_units(table) == units and sweep.read_table(table) == rows
    sweep.plot(sweep.read_table(table), metric, param, None, tmp_path / "s.png", units=sweep.table_units(table))
    (ax,) = figures[0].axes
    assert ax.get_xlabel() == f"{param} [Hz]" and ax.get_ylabel() == f"{metric} [m/s^2]"
    assert sweep.parameter_label("controllers.hub_pd.kp") == "controllers.hub_pd.kp (SI units)"

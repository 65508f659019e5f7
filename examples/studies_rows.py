"""Two diagnostic studies behind rows of the reproductions (numbers quoted in their files).

``imsc``: why seed 000's rule-designed IMSC reads -149 % (true coordinate) / -701 % (the modal
filter's estimate) at mode 2. Link 3's mode-2 amplitude (the amplitude-spectrum peak nearest the
model's mode 2, as the reproduction's rows read it) without IMSC, with IMSC, and both again with
the patch sensors' noise and 16-bit A/D taken off (``QUIET``).

``harmonic``: whether seed 004's ~10 Hz tip-acceleration peak under PD is mode 1's third
harmonic. The ring-down after the move (1-4 s), at the 45 deg step and at 1/2 and 1/4 of it, with
and without the gear's Coulomb friction: the peak near 3 f1 and its level against mode 1's. For
a cubic nonlinearity A3 / A1 scales as A1^2 (40 log10 of the fundamental's ratio, in dB).

    python examples/studies_rows.py imsc|harmonic
"""

from __future__ import annotations

import sys

import numpy as np

from flexlink import evaluation, metrics
from flexlink.runner import run_one

IMSC = "scenarios/seed000_3prr_circle_imsc_chain.toml"
CIRCLE = "scenarios/seed000_3prr_circle_chain.toml"
QUIET = [f"sensors.link{j}_s{k}.electrical={{ noise_std = 0.0 }}" for j in (1, 2, 3) for k in (1, 2, 3)]
CLIPPED = [f"controllers.imsc{j}.output_limit=1e-9" for j in (1, 2, 3)]
PD = "scenarios/seed004_single_link_pd_chain.toml"
STEP = 0.7853981633974483


def imsc() -> None:
    runs = {"circle": (CIRCLE, []), "filtered": (IMSC, CLIPPED), "imsc": (IMSC, []),
            "filtered_quiet": (IMSC, CLIPPED + QUIET), "imsc_quiet": (IMSC, QUIET)}
    for name, (path, overrides) in runs.items():
        run = evaluation.RunData(name, run_one(path, overrides, modes=2))
        values = []
        for series in ("sensors/link3_q1", "sensors/link3_q2", "controllers/imsc3/eta1", "controllers/imsc3/eta2"):
            if series in run.record.result.series:
                mode = 1 if series.endswith("1") else 2
                metric = evaluation.SpectralMetric(kind="mode_amplitude", series=series, link="link3", mode=mode)
                values.append(f"{series.split('/')[-1]}@{mode} {metric.evaluate(run):.4g}")
        print(name, "  ".join(values), flush=True)


def harmonic() -> None:
    for friction in (1.5, 0.0):
        for scale in (1.0, 0.5, 0.25):
            record = run_one(PD, [f"actuators.drive.coulomb_friction={friction}",
                                  f"controllers.hub_pd.reference.amplitude={scale * STEP}"])
            t, y = metrics.window(record.result.t("sensors/tip_accel.y"), record.result["sensors/tip_accel.y"], 1.0)
            f, a = metrics.amplitude_spectrum(t, y)

            def peak(lo, hi):
                k = np.flatnonzero((f >= lo) & (f <= hi))
                k = k[np.argmax(a[k])]
                return f[k], a[k]

            f1, a1 = peak(2.8, 3.8)
            f3, a3 = peak(2.85 * f1, 3.15 * f1)
            print(f"friction {friction} N m, step x{scale}: f1 {f1:.3f} Hz A1 {a1:.4g} m/s^2; "
                  f"peak near 3 f1 = {3 * f1:.3f}: {f3:.3f} Hz, A3/A1 {20 * np.log10(a3 / a1):.2f} dB", flush=True)


if __name__ == "__main__":
    {"imsc": imsc, "harmonic": harmonic}[sys.argv[1]]()

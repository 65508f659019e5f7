"""``flexlink report``: one static HTML page of reproductions, opened from disk (no server).

For each reproduction file: its pass counts kept apart by role (validation: a prediction;
calibration: an input was chosen on the row), the rows with their paper sources and gates,
the runs' inputs by provenance (printed, calibrated, assumed, with the rule), the paper's own
inconsistencies (``[[paper_notes]]``), the sensitivity ranges (``--sensitivity``) and the runs
side by side (``compare.plot``, one PNG per file, its caption naming the paper's figures).
"""

from __future__ import annotations

import html
import json
import shutil
from pathlib import Path

from flexlink import compare, files, report_text
from flexlink.reproduction import Loaded

STYLE = """
body { font: 14px/1.4 sans-serif; margin: 1.5em; max-width: 1350px; color: #222 }
h1 { font-size: 1.5em } h2 { font-size: 1.2em; margin-top: 2em; border-bottom: 1px solid #ccc }
table { border-collapse: collapse; margin: 0.6em 0; width: 100% }
td, th { border: 1px solid #ddd; padding: 2px 6px; vertical-align: top; font-size: 12px }
th { background: #f3f3f3; text-align: left } td.num { text-align: right; white-space: nowrap }
tr.calibration td { background: #fff8e1 } .pass { color: #1b7f1b; font-weight: bold }
.fail { color: #b00020; font-weight: bold } .none { color: #777 } img { max-width: 100%; border: 1px solid #eee }
.counts { font-weight: bold } figcaption { font-size: 12px; color: #555 } ul { margin: 0.3em 0 }
"""


def _e(value) -> str:
    return html.escape(str(value))


def _pass(value) -> str:
    return {True: '<span class="pass">pass</span>', False: '<span class="fail">FAIL</span>',
            None: '<span class="none">reported</span>'}[value]


def section(report: dict, image: str | None, title: str | None) -> str:
    """The HTML of one reproduction: counts, rows, inputs, paper notes, sensitivity, figure."""
    parts = [f"<h2 id=\"{_e(report['reproduction'])}\">{_e(report['reproduction'])}: {_e(report['description'])}</h2>",
             f"<p class=\"counts\">{_e(report_text.counts(report))}</p>",
             "<table><tr><th>id</th><th>role</th><th>run</th><th>metric</th><th>simulated</th><th>paper</th>"
             "<th>gate</th><th>pass</th><th>source</th></tr>"]
    for row in report["rows"]:
        parts.append(f"<tr class=\"{row['role']}\"><td>{_e(row['id'] or '')}</td><td>{row['role']}</td>"
                     f"<td>{_e(row['run'] or '')}</td><td>{_e(row['metric'])}</td>"
                     f"<td class=\"num\">{_e(report_text.order_or_value(row['simulated']))}</td>"
                     f"<td class=\"num\">{_e(report_text.order_or_value(row['paper']))}</td>"
                     f"<td>{_e(report_text.gate(row))}</td><td>{_pass(row['pass'])}</td><td>{_e(row['source'])}</td></tr>")
    parts.append("</table>")
    ranges = [(row, s) for row in report["rows"] for s in row.get("sensitivity", [])]
    if ranges:
        parts.append("<h3>Sensitivity to assumed inputs</h3><table><tr><th>row</th><th>input</th><th>nominal</th>"
                     "<th>row value (nominal)</th><th>at low</th><th>at high</th></tr>")
        for row, s in ranges:
            parts.append(f"<tr><td>{_e(row['id'] or row['metric'])}</td><td>{_e(s['input'])}</td>"
                         f"<td class=\"num\">{_e(s['value'])}</td>"
                         f"<td class=\"num\">{_e(report_text.order_or_value(row['simulated']))}</td>"
                         f"<td class=\"num\">x{s['low']:g}: {_e(report_text.order_or_value(s['at_low']))}</td>"
                         f"<td class=\"num\">x{s['high']:g}: {_e(report_text.order_or_value(s['at_high']))}</td></tr>")
        parts.append("</table>")
    if any(report["inputs"].values()):
        parts.append("<h3>Inputs of the runs</h3><table><tr><th>run</th><th>input</th><th>value</th>"
                     "<th>provenance</th><th>source / rule</th><th>calibrated on</th></tr>")
        for run, inputs in report["inputs"].items():
            for p in inputs:
                parts.append(f"<tr><td>{_e(run)}</td><td>{_e(p['key'])}</td><td>{_e(p.get('value', ''))}</td>"
                             f"<td>{_e(p['provenance'])}</td><td>{_e(p['source'])}</td>"
                             f"<td>{_e(', '.join(p.get('calibrated_by', [])))}</td></tr>")
        parts.append("</table>")
    if report["paper_notes"]:
        parts.append("<h3>The paper's own inconsistencies</h3><ul>")
        parts += [f"<li><b>{_e(n['where'])}</b>: {_e(n['note'])} <i>This file: {_e(n['action'])}</i></li>"
                  for n in report["paper_notes"]]
        parts.append("</ul>")
    if report["notes"]:
        parts.append("<h3>Notes</h3><ul>" + "".join(f"<li>{_e(n)}</li>" for n in report["notes"]) + "</ul>")
    if image:
        parts.append(f"<figure><img src=\"{_e(image)}\" alt=\"runs of {_e(report['reproduction'])}\">"
                     f"<figcaption>{_e(title or '')}</figcaption></figure>")
    return "\n".join(parts)


def page(sections: list[str], reports: list[dict]) -> str:
    """The whole page: a summary table (per reproduction, validation and calibration counts) and
    the sections."""
    summary = ["<table><tr><th>reproduction</th><th>validation passed</th><th>validation failed</th>"
               "<th>calibration passed</th><th>calibration failed</th><th>reported</th></tr>"]
    for r in reports:
        v, c = r["validation"], r["calibration"]
        summary.append(f"<tr><td><a href=\"#{_e(r['reproduction'])}\">{_e(r['reproduction'])}</a></td>"
                       f"<td class=\"num\">{v['passed']}</td><td class=\"num\">{v['failed']}</td>"
                       f"<td class=\"num\">{c['passed']}</td><td class=\"num\">{c['failed']}</td>"
                       f"<td class=\"num\">{sum(row['pass'] is None for row in r['rows'])}</td></tr>")
    summary.append("</table>")
    return ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>flexlink reproductions</title>"
            f"<style>{STYLE}</style></head><body><h1>flexlink reproductions</h1>"
            "<p>Validation rows are predictions: nothing in their runs was chosen on the number they compare. "
            "Calibration rows (shaded) check a number an input was chosen on.</p>"
            + "\n".join(summary) + "\n" + "\n".join(sections) + "</body></html>\n")


def write(items: list[Loaded | Path], out: Path, sensitivity: bool = False) -> Path:
    """For each item, a reproduction file (run here) or a comparison already made (the JSON of
    ``compare --save`` or of an earlier report, its PNG beside it if any): draw its runs to
    ``out/<name>.png``, keep its comparison as ``out/<name>.json`` and write ``out/index.html``
    with the items done so far after each (atomically: never half-written); returns the page's
    path."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "index.html"
    sections, reports = [], []
    for item in items:
        if isinstance(item, Path):
            report, title = json.loads(item.read_text()), None
            image = f"{report['reproduction']}.png"
            drawn = item.with_name(image)
            if drawn.is_file() and drawn.resolve() != (out / image).resolve():
                with files.atomic_output(out / image) as tmp:
                    shutil.copyfile(drawn, tmp)
            image = image if (out / image).is_file() else None
        else:
            result = compare.compare(item, sensitivity=sensitivity)
            report = result.to_json()
            files.write_atomic(out / f"{result.reproduction}.json", json.dumps(report, indent=2, allow_nan=False) + "\n")
            image = f"{result.reproduction}.png"
            with files.atomic_output(out / image) as tmp:
                compare.plot(item, result, tmp)
            spec = item.reproduction.plot
            title = spec.title if spec and spec.title else item.reproduction.description
        if isinstance(item, Path) and item != out / f"{report['reproduction']}.json":
            files.write_atomic(out / f"{report['reproduction']}.json", json.dumps(report, indent=2, allow_nan=False) + "\n")
        sections.append(section(report, image, title or report.get("description", "")))
        reports.append(report)
        files.write_atomic(path, page(sections, reports))  # the page so far: whole at every step
    return path

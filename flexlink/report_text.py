"""Layer 7, beside the recording: reports as text (the CLI's tables, the recording's metrics page).

The library hands reports back as data (``metrics.PaperRow``, ``compare.RowResult``); this is
where their numbers become the strings a table shows.
"""

from __future__ import annotations

from types import SimpleNamespace

from flexlink.metrics import PaperRow, Undefined


def value(v, digits: int = 4, signed: bool = False) -> str:
    """A value as a table shows it: numbers to ``digits`` significant digits, lists in brackets,
    "-" for none or undefined."""
    if v is None or isinstance(v, Undefined):
        return "-"
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, list):
        return "[" + ", ".join(value(x, digits, signed) for x in v) + "]"
    return f"{v:+.{digits}g}" if signed else f"{v:.{digits}g}"


def paper_table(rows: list[PaperRow]) -> list[tuple[str, str, str, str]]:
    """``metrics.paper_rows`` as text (metric, simulated, paper, error %)."""
    return [(r.metric, value(r.simulated), value(r.paper), "" if r.error_pct is None else value(r.error_pct, 3, signed=True))
            for r in rows]


def tolerance(t) -> str:
    """A row's tolerance (``reproduction.Tolerance``) as a table shows it (``±30 %``, ``>= 90``; ``reported``: not gated)."""
    if t is None:
        return "reported"
    parts = []
    if t.rel is not None:
        parts.append(f"±{100 * t.rel:g} %")
    if t.abs is not None:
        parts.append(f"±{t.abs:g}")
    if t.min is not None:
        parts.append(f">= {t.min:g}")
    if t.max is not None:
        parts.append(f"<= {t.max:g}")
    return ", ".join(parts)


def order_or_value(v) -> str:
    """A reproduction row's simulated or paper value: a number, a ranking's order (``a < b < c``)
    or a trend's sign (``falls``)."""
    if isinstance(v, list) and all(isinstance(x, str) for x in v):
        return " < ".join(v)
    return value(v)


def gate(row: dict) -> str:
    """What gates a row of ``compare.Comparison.to_json()``: its tolerance, ``same order`` (a
    ranking), ``same sign`` (a trend), or ``reported: <reason>``."""
    if row["tolerance"] is not None:  # its JSON form: the bounds it gives
        return tolerance(SimpleNamespace(**{k: row["tolerance"].get(k) for k in ("rel", "abs", "min", "max")}))
    if row["reason"] is None:
        return "same order" if isinstance(row["paper"], list) else "same sign"
    return f"reported: {row['reason']}"


def counts(report: dict) -> str:
    """``validation 10 passed, 4 failed; calibration 3 passed, 0 failed; 2 reported``."""
    v, c = report["validation"], report["calibration"]
    reported = sum(r["pass"] is None for r in report["rows"])
    return (f"validation {v['passed']} passed, {v['failed']} failed; calibration {c['passed']} passed, "
            f"{c['failed']} failed; {reported} reported")

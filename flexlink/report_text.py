"""Layer 7, beside the recording: reports as text (the CLI's tables, the recording's metrics page).

The library hands reports back as data (``metrics.PaperRow``, ``compare.RowResult``); this is
where their numbers become the strings a table shows.
"""

from __future__ import annotations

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

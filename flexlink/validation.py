"""Checks of a scenario's raw TOML data beside its schema, every problem of a file at once.

* every number is finite and at most ``LARGEST`` in magnitude: TOML has ``inf`` and ``nan``,
  which the schema's bounds would let through (``length = inf`` is "greater than 0") or report
  without the key, and a length of 1e300 overflows the beam's formulas;
* unknown keys are reported as unknown, with the nearest missing key of the same table
  (``lenght``: "unknown key (did you mean 'length'?)") rather than hidden behind "Field
  required";
* the pydantic errors of a table are all reported, one line each, ``file: key: message``.
"""

from __future__ import annotations

import difflib
import math
from typing import Any

from pydantic import ValidationError

LARGEST = 1e20  # SI units: Young's moduli are ~1e11 Pa, rigid stand-ins in the tests 2e15; lengths enter to the 6th power


def key_path(data: Any, loc: tuple) -> str:
    """Dotted key path of a pydantic error location (``links.beam.section.width``), written
    against the input: the tags pydantic adds for tagged unions and union members are skipped."""
    parts: list[str] = []
    node = data
    for i, item in enumerate(loc):
        if isinstance(node, list) and isinstance(item, int):
            parts[-1] += f"[{item}]"
            node = node[item] if item < len(node) else None
        elif isinstance(node, dict) and item in node:
            parts.append(str(item))
            node = node[item]
        elif isinstance(node, dict) and item != node.get("kind") and i == len(loc) - 1:
            parts.append(str(item))  # a missing or unknown key (the last; one before it is a union's tag)
            node = None
    return ".".join(parts) or "(top level)"


def bad_numbers(data: Any, prefix: str = "") -> list[tuple[str, str]]:
    """(key path, problem) of every number in nested tables and arrays that is not finite or
    beyond ``LARGEST``."""
    if isinstance(data, (int, float)) and not isinstance(data, bool):
        if isinstance(data, float) and not math.isfinite(data):
            return [(prefix, f"must be a finite number, got {data}")]
        return [] if abs(data) <= LARGEST else [(prefix, f"must be at most {LARGEST:g} in magnitude, got {data:g}")]
    if isinstance(data, dict):
        return [hit for k, v in data.items() for hit in bad_numbers(v, f"{prefix}.{k}" if prefix else str(k))]
    if isinstance(data, list):
        return [hit for i, v in enumerate(data) for hit in bad_numbers(v, f"{prefix}[{i}]")]
    return []


def number_problems(source: str, data: dict) -> list[str]:
    return [f"{source}: {key}: {problem}" for key, problem in bad_numbers(data)]


def validation_problems(source: str, data: Any, exc: ValidationError, prefix: tuple = ()) -> list[str]:
    """One line per key of a ``ValidationError``; union members' messages at one key joined."""
    errors = exc.errors()
    missing: dict[str, list[str]] = {}
    for err in errors:
        if err["type"] == "missing":
            parent = key_path(data, prefix + tuple(err["loc"][:-1]))
            missing.setdefault(parent, []).append(str(err["loc"][-1]))
    by_key: dict[str, list[str]] = {}
    for err in sorted(errors, key=lambda e: e["type"] != "extra_forbidden"):  # unknown keys first
        key = key_path(data, prefix + tuple(err["loc"]))
        if err["type"] == "extra_forbidden":
            parent, _, name = key.rpartition(".")
            near = difflib.get_close_matches(name, missing.get(parent or "(top level)", []), n=1)
            msg = "unknown key" + (f" (did you mean {near[0]!r}?)" if near else "")
        else:
            msg = "\\n".join(err["msg"].removeprefix("Value error, ").splitlines())  # a quoted input's line breaks: one line
        if msg not in by_key.setdefault(key, []):
            by_key[key].append(msg)
    return [f"{source}: {key}: {' or '.join(msgs)}" for key, msgs in by_key.items()]

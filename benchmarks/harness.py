"""Shared timing and table helpers for the benchmarks."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Row:
    """One line of the results table.

    ``kind`` is "timing" (``median`` seconds per unit, ``ratio`` to ``baseline``), "memory" (``median``: the amount) or
    "accuracy" (``median``, ``p95``, ``max`` of an error in ``unit``) or "rate" (``median``
    per second, ``ratio`` to ``baseline``). ``p5`` and ``p95`` of a timing or a rate are the spread of its
    repeats (the run-to-run noise of a shared machine), in ``unit``.
    """

    group: str
    name: str
    kind: str
    median: float
    unit: str
    baseline: str = ""
    ratio: float = float("nan")
    p95: float = float("nan")
    max: float = float("nan")
    note: str = ""
    p5: float = float("nan")


def _per_call(fn: Callable[[], object], number: int) -> float:
    start = time.perf_counter()
    for _ in range(number):
        fn()
    return (time.perf_counter() - start) / number


def median_time(fn: Callable[[], object], repeat: int = 7, number: int = 1) -> float:
    """Median over ``repeat`` runs of the wall time of ``number`` calls of ``fn``, per call (s)."""
    fn()  # warm up
    return float(np.median([_per_call(fn, number) for _ in range(repeat)]))


def timing_row(group, name, fn, baseline_name, baseline_fn, unit_scale=1.0, unit="s", repeat=7, number=1, note=""):
    """Time ``fn`` and ``baseline_fn`` alternately, repeat by repeat, so both see the same load.

    The row's median is ``fn``'s (times ``unit_scale``); its ratio is median(fn) / median(baseline).
    """
    fn(), baseline_fn()  # warm up
    times, base = [], []
    for _ in range(repeat):
        times.append(_per_call(fn, number))
        base.append(_per_call(baseline_fn, number))
    t, t0 = float(np.median(times)), float(np.median(base))
    p5, p95 = (float(v) * unit_scale for v in np.percentile(times, [5, 95]))
    return Row(group, name, "timing", t * unit_scale, unit, baseline_name, t / t0, p5=p5, p95=p95, note=note)


def accuracy_row(group, name, errors, unit_scale=1e3, unit="mm", note=""):
    """Median, p95 and max of ``errors`` (given in SI units, shown times ``unit_scale``)."""
    e = np.asarray(errors, dtype=float) * unit_scale
    return Row(group, name, "accuracy", float(np.median(e)), unit, p95=float(np.percentile(e, 95)),
               max=float(np.max(e)), note=note)


def _fmt(v: float) -> str:
    if v != v:  # NaN
        return ""
    return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.3e}"


def markdown_table(rows: list[Row]) -> str:
    """The rows as a markdown table."""
    lines = [
        "| group | measurement | median | unit | baseline (same run) | ratio | p5 | p95 | max | note |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.group} | {r.name} | {_fmt(r.median)} | {r.unit} | {r.baseline} | {_fmt(r.ratio)} | "
            f"{_fmt(r.p5)} | {_fmt(r.p95)} | {_fmt(r.max)} | {r.note} |"
        )
    return "\n".join(lines)

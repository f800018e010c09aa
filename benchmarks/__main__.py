"""Run the benchmark modules and write their table to ``build/bench/results.md`` (not tracked).

Usage: ``python -m benchmarks [--readme] [name ...]`` (names of ``bench_*.py`` modules without the
prefix; all of them by default). ``--readme`` (``make bench-readme``) also writes the tracked
``benchmarks/results.md`` and the README's table; only a run of every module may do that.
"""

from __future__ import annotations

import importlib
import platform
import re
import sys
from pathlib import Path

from .harness import markdown_table

HERE = Path(__file__).parent
README = HERE.parent / "README.md"
RESULTS = HERE.parent / "build" / "bench" / "results.md"
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"


def machine() -> str:
    """The CPU model and core count of this machine, for the table's header (figures differ ~2x between machines)."""
    import os

    try:
        with open("/proc/cpuinfo") as info:
            model = next(line.split(":", 1)[1].strip() for line in info if line.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.processor() or platform.machine()
    return f"{model}, {os.cpu_count()} cores"


def main(argv: list[str]) -> None:
    readme = "--readme" in argv
    chosen = [a for a in argv if a != "--readme"]
    if readme and chosen:
        raise SystemExit("--readme writes the whole table: run every module (no names)")
    names = chosen or sorted(p.stem[len("bench_"):] for p in HERE.glob("bench_*.py"))
    rows = []
    for name in names:
        module = importlib.import_module(f"benchmarks.bench_{name}")
        print(f"running {name} ...", flush=True)
        rows.extend(module.rows())
    import numpy

    header = (
        f"Measured by `make bench` on {platform.machine()} ({machine()}), Python {platform.python_version()}, "
        f"numpy {numpy.__version__}; {len(rows)} rows. Timings are medians, p5 and p95 the spread "
        "of their repeats; the ratio to a baseline timed in the same run is the figure to trust."
    )
    table = f"{header}\n\n{markdown_table(rows)}\n"
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(f"# Benchmark results\n\n{table}")
    if readme:
        (HERE / "results.md").write_text(f"# Benchmark results\n\n{table}")
        text = README.read_text()
        if BEGIN in text:
            text = re.sub(f"{BEGIN}.*?{END}", lambda _: f"{BEGIN}\n{table}{END}", text, flags=re.S)
            README.write_text(text)
    print(table)
    print(f"wrote {RESULTS}" + (", benchmarks/results.md and the README's table" if readme else ""))


if __name__ == "__main__":
    main(sys.argv[1:])

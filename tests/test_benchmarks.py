"""The benchmark harness: spreads that bracket the median, and a run that leaves tracked files alone."""

import pytest

from benchmarks import __main__ as bench_main
from benchmarks.harness import markdown_table, timing_row


def test_a_timing_row_gives_its_median_inside_the_spread_of_its_repeats():
    row = timing_row("g", "sum", lambda: sum(range(2000)), "baseline", lambda: sum(range(200)), unit_scale=1e6,
                     unit="µs", repeat=9, number=20)
    assert row.p5 <= row.median <= row.p95
    assert row.ratio > 1  # ten times the work: a ratio that cannot be below one on any machine
    assert "| p5 | p95 |" in markdown_table([row])


def test_a_partial_run_cannot_write_the_readme_table():
    with pytest.raises(SystemExit, match="run every module"):
        bench_main.main(["--readme", "kinematics"])


def test_a_run_writes_only_the_untracked_results_file(tmp_path, monkeypatch):
    readme, results = tmp_path / "README.md", tmp_path / "build" / "results.md"
    readme.write_text("before")
    monkeypatch.setattr(bench_main, "README", readme)
    monkeypatch.setattr(bench_main, "RESULTS", results)
    monkeypatch.setattr(bench_main, "HERE", tmp_path)  # where benchmarks/results.md would be written
    monkeypatch.setattr(bench_main.importlib, "import_module", lambda name: type("M", (), {"rows": staticmethod(
        lambda: [timing_row("g", "n", lambda: None, "b", lambda: None, repeat=3)])}))
    bench_main.main(["tiny"])
    assert "| g | n |" in results.read_text()
    assert readme.read_text() == "before" and not (tmp_path / "results.md").exists()

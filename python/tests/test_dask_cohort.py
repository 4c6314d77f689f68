"""The Dask cohort example writes, for every row, the CLI's image for that row."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import PYTHON_DIR, cli_render, max_diff, read_png

EXAMPLE = PYTHON_DIR / "examples" / "dask_cohort.py"
COHORT = PYTHON_DIR / "examples" / "cohort.csv"


def run_example(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(EXAMPLE), *args], capture_output=True, text=True, timeout=600)


def test_cohort_images_equal_the_cli(tmp_path: Path) -> None:
    out = tmp_path / "out"
    p = run_example("graphs/demo.toml", str(COHORT), str(out), "--size", "64x64")
    assert p.returncode == 0, p.stdout + p.stderr
    with open(COHORT, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3
    assert "rendered 3 of 3 cases" in p.stdout
    assert sorted(x.name for x in out.iterdir()) == sorted(f"{r['case']}.png" for r in rows), "only the PNGs, no temporary files"
    images = {}
    for r in rows:
        sets = [s for s in r["set"].split(";") if s]
        expected = cli_render("graphs/demo.toml", tmp_path / f"cli-{r['case']}.png", size=(64, 64), sets=sets)
        got = read_png(out / f"{r['case']}.png")
        diff = max_diff(got, expected)
        print(f"{r['case']}: max difference to the CLI {diff}/255")
        assert diff <= 1, r["case"]
        images[r["case"]] = got
    # The rows differ, so a mix-up between rows would show.
    names = sorted(images)
    for a in names:
        for b in names:
            if a < b:
                assert max_diff(images[a], images[b]) > 10, (a, b)


def test_a_failing_row_is_reported_and_the_others_written(tmp_path: Path) -> None:
    cohort = tmp_path / "cohort.csv"
    cohort.write_text('case,set\ngood,2.opacity=0.2\nbad,"9.opacity=0.2"\n')
    out = tmp_path / "out"
    p = run_example("graphs/demo.toml", str(cohort), str(out), "--size", "16x16")
    assert p.returncode == 1
    assert "bad: FAILED: ValueError: --set 9.opacity=0.2: there is no node 9" in p.stderr
    assert sorted(x.name for x in out.iterdir()) == ["good.png"]


def test_cohort_needs_a_case_column(tmp_path: Path) -> None:
    cohort = tmp_path / "cohort.csv"
    cohort.write_text("id,set\n1,\n")
    p = run_example("graphs/demo.toml", str(cohort), str(tmp_path / "out"))
    assert p.returncode != 0 and "needs a `case` column" in p.stderr



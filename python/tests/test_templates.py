"""Case templates from Python: load_graph(template, fill=row) renders what
`volgraph batch` renders for that row of its cases table."""

from __future__ import annotations

import csv
import pickle
from pathlib import Path

import pytest

import volgraph
from conftest import max_diff, read_png, run_cli

TEMPLATE = "examples/cohort/template.toml"
CASES = "examples/cohort/cases.csv"


def test_filled_template_equals_batch(tmp_path: Path) -> None:
    out = tmp_path / "out"
    p = run_cli("batch", TEMPLATE, "--cases", CASES, "--out", str(out), "--size", "40x40")
    assert p.returncode == 0, p.stderr
    with open(CASES, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    images = []
    for row in rows:
        fill = {k: v for k, v in row.items() if k not in ("case", "set")}
        sets = [s.strip() for s in (row["set"] or "").split(";") if s.strip()]
        g = volgraph.load_graph(TEMPLATE, fill=fill)
        got = volgraph.render(g, size=(40, 40), set=sets)
        expected = read_png(out / f"{row['case']}.png")
        diff = max_diff(got, expected)
        print(f"{row['case']}: max difference to volgraph batch {diff}/255")
        assert diff <= 1
        # A pickled filled graph (a dask task's argument) renders the same.
        again = volgraph.render(pickle.loads(pickle.dumps(g)), size=(40, 40), set=sets)
        assert max_diff(again, got) == 0
        images.append(got)
    assert max_diff(images[0], images[1]) > 10, "rows with other overlays must differ"


def test_numbers_fill_number_parameters_and_unfilled_placeholders_raise() -> None:
    g = volgraph.load_graph(
        TEMPLATE,
        fill={"anatomy": "../../data/mni_icbm152_t1.nii.gz", "overlay": "../../data/mni_icbm152_gm.nii.gz", "window_center": 120},
    )
    node = next(n for n in g.nodes if n["id"] == 2)
    assert node["params"]["window_center"] == 120
    assert volgraph.check(g) == []
    with pytest.raises(volgraph.GraphError) as e:
        volgraph.load_graph(TEMPLATE, fill={"anatomy": "a.nii"})
    codes = {(d.code, d.node) for d in e.value.diagnostics}
    assert ("E020", 2) in codes and ("E020", 4) in codes, codes

"""Render a cohort with Dask: one task per row of a CSV, one PNG per case.

    python python/examples/dask_cohort.py graphs/demo.toml python/examples/cohort.csv out/ --size 64x64

The cohort CSV has a header. Column ``case`` names each row's output,
``<out>/<case>.png``; the optional column ``set`` holds ``;``-separated
``--set`` assignments for that row (``2.opacity=0.3;camera.eye=[0,-600,0]``;
quote the field, as its values hold commas). Other columns are ignored.

Each row is a task on a ``distributed.LocalCluster`` (two worker processes
of one thread each by default): the worker loads the graph, applies the
row's assignments, renders (one renderer per worker process, kept between
its tasks) and writes the PNG atomically (a temporary file, then a rename).
A summary is printed at the end; the exit status is 1 when a case failed.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import tempfile
import time
from dataclasses import dataclass


@dataclass
class Case:
    name: str
    sets: list[str]


def read_cohort(path: str) -> list[Case]:
    """The rows of the cohort CSV; ValueError on a missing or repeated case name."""
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None or "case" not in reader.fieldnames:
            raise ValueError(f"{path}: the header needs a `case` column (got {reader.fieldnames})")
        cases: list[Case] = []
        seen: set[str] = set()
        for line, row in enumerate(reader, start=2):
            name = (row.get("case") or "").strip()
            if not name or name in (".", "..") or "/" in name or "\\" in name:
                raise ValueError(f"{path}:{line}: `{name}` cannot name an output file")
            if name in seen:
                raise ValueError(f"{path}:{line}: case `{name}` appears twice")
            seen.add(name)
            sets = [s.strip() for s in (row.get("set") or "").split(";") if s.strip()]
            cases.append(Case(name, sets))
    return cases


def render_case(graph: str, case: Case, size: tuple[int, int] | None, out_dir: str) -> dict:
    """Runs on a worker: load, apply the row's assignments, render, write the PNG."""
    import numpy as np
    from PIL import Image

    import volgraph

    start = time.perf_counter()
    g = volgraph.load_graph(graph)
    for s in case.sets:
        g.set(s)
    rgba = volgraph.render(g, size=size)
    assert rgba.dtype == np.uint8 and rgba.shape[2] == 4
    target = os.path.join(out_dir, f"{case.name}.png")
    fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=f".{case.name}.", suffix=".png.tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            Image.fromarray(rgba, "RGBA").save(f, format="PNG")
        os.replace(tmp, target)
    except BaseException:
        os.unlink(tmp)
        raise
    return {"case": case.name, "path": target, "seconds": time.perf_counter() - start, "worker": os.getpid()}


def parse_size(text: str) -> tuple[int, int]:
    w, _, h = text.lower().partition("x")
    try:
        return int(w), int(h)
    except ValueError:
        raise argparse.ArgumentTypeError(f"`{text}` is not WIDTHxHEIGHT, e.g. 64x64") from None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("graph", help="the graph file every case starts from")
    ap.add_argument("cohort", help="the cohort CSV (columns case[, set])")
    ap.add_argument("out", help="folder for <case>.png")
    ap.add_argument("--size", type=parse_size, help="image size WIDTHxHEIGHT (default: the graph's)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    args = ap.parse_args(argv)

    from dask.distributed import Client, LocalCluster, as_completed

    cases = read_cohort(args.cohort)
    graph = os.path.abspath(args.graph)
    out_dir = os.path.abspath(args.out)
    os.makedirs(out_dir, exist_ok=True)

    start = time.perf_counter()
    done: list[dict] = []
    failed: list[tuple[str, BaseException]] = []
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, Client(cluster) as client:
        futures = {
            client.submit(render_case, graph, c, args.size, out_dir, key=f"render-{c.name}", pure=False): c.name for c in cases
        }
        for fut in as_completed(futures):
            try:
                done.append(fut.result())
            except Exception as e:  # a case's failure is reported, the others go on
                failed.append((futures[fut], e))
    total = time.perf_counter() - start

    for r in sorted(done, key=lambda r: r["case"]):
        print(f"{r['case']}: {r['path']} ({r['seconds']:.2f} s, worker pid {r['worker']})")
    for name, error in failed:
        print(f"{name}: FAILED: {type(error).__name__}: {error}", file=sys.stderr)
    workers = len({r["worker"] for r in done})
    print(f"rendered {len(done)} of {len(cases)} cases in {total:.1f} s on {args.workers} workers ({workers} used)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

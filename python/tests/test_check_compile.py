"""check, compile and GraphError against what `volgraph check` / `volgraph compile` print."""

from __future__ import annotations

import json
import pickle
import re
from pathlib import Path

import pytest

import volgraph
from conftest import run_cli

BROKEN = Path("tests/in/broken")


def cli_locations(graph: Path | str) -> list[tuple[str, str, int, int]]:
    """(first line, file, line, column) of each diagnostic `volgraph check` prints."""
    p = run_cli("check", str(graph))
    assert p.returncode != 0, p.stderr
    heads = [l for l in p.stderr.splitlines() if l.startswith("error[")]
    places = re.findall(r"┌─ (.+):(\d+):(\d+)$", p.stderr, flags=re.M)
    assert len(heads) == len(places), p.stderr
    return [(h, f, int(l), int(c)) for h, (f, l, c) in zip(heads, places)]


def test_out_of_range_carries_node_and_place() -> None:
    graph = BROKEN / "out_of_range.toml"
    with pytest.raises(volgraph.GraphError) as e:
        volgraph.compile(graph)
    (d,) = e.value.diagnostics
    assert isinstance(e.value, volgraph.VolgraphError)
    assert (d.code, d.node, d.line, d.column) == ("E005", 2, 12, 22)
    assert d.file == str(graph) and d.label == "out of range"
    # The CLI prints the same problem at the same place.
    assert cli_locations(graph) == [(f"error[E005]: node 2: {d.message}", str(graph), 12, 22)]
    assert str(d) == f"error[E005]: node 2: {d.message} ({graph})"
    # The message is the CLI's report.
    message = str(e.value)
    assert "error[E005]: node 2:" in message and f"{graph}:12:22" in message and "params = { opacity = 3.5 }" in message
    # render and check see the same problem.
    with pytest.raises(volgraph.GraphError) as r:
        volgraph.render(graph, size=(8, 8))
    assert r.value.diagnostics == [d]
    assert volgraph.check(graph) == [d]


@pytest.mark.parametrize("name", ["several_at_once", "duplicate_id", "unknown_param", "port_mismatch", "cycle", "wrong_type"])
def test_every_diagnostic_where_the_cli_puts_it(name: str) -> None:
    graph = BROKEN / f"{name}.toml"
    got = volgraph.check(graph)
    assert got, name
    located = [(str(d).removesuffix(f" ({d.file})"), d.file, d.line, d.column) for d in got if d.line is not None]
    assert located == cli_locations(graph)


def test_columns_count_characters_as_the_cli_does(tmp_path: Path) -> None:
    # Non-ASCII text before a span on its line: columns are characters, not bytes.
    text = (BROKEN / "out_of_range.toml").read_text()
    assert "params = { opacity = 3.5 }" in text
    graph = tmp_path / "grün.toml"
    graph.write_text(text.replace("params = { opacity = 3.5 }", 'params = { tf = "grün→blau", opacity = 3.5 }'))
    got = volgraph.check(graph)
    (d,) = [d for d in got if d.code == "E005"]
    assert (d.line, d.column) == (12, 40)  # byte 43 of the line
    located = [(str(d).removesuffix(f" ({d.file})"), d.file, d.line, d.column) for d in got if d.line is not None]
    assert located == cli_locations(graph)


def test_unparsable_graph_raises_on_load() -> None:
    with pytest.raises(volgraph.GraphError) as e:
        volgraph.load_graph(BROKEN / "syntax_error.toml")
    (d,) = e.value.diagnostics
    assert (d.code, d.line, d.column, d.node) == ("G002", 8, 8, None)
    with pytest.raises(volgraph.GraphError) as e:
        volgraph.load_graph("no/such/graph.toml")
    (d,) = e.value.diagnostics
    assert (d.code, d.line, d.column) == ("G001", None, None)


def test_no_data_accepts_absent_files() -> None:
    graph = BROKEN / "missing_file.toml"
    assert volgraph.check(graph, no_data=True) == []
    (d,) = volgraph.check(graph)
    assert (d.code, d.node, d.line, d.column) == ("E015", 1, 6, 19)
    assert d.notes == ["paths are relative to the graph file's folder"]
    assert [(f, l, c) for _, f, l, c in cli_locations(graph)] == [(str(graph), 6, 19)]
    assert run_cli("check", "--no-data", str(graph)).returncode == 0
    # compile follows the same rule.
    assert "fn fs_main" in volgraph.compile(graph, no_data=True).wgsl
    with pytest.raises(volgraph.GraphError, match="E015"):
        volgraph.compile(graph)


def test_compile_equals_the_cli(tmp_path: Path) -> None:
    c = volgraph.compile("graphs/demo.toml")
    assert isinstance(c.plan, dict) and isinstance(c.wgsl, str)
    assert len(c.plan["chains"]) == 2
    assert "fn fs_main" in c.wgsl
    wgsl = run_cli("compile", "graphs/demo.toml", "-o", str(tmp_path / "demo.wgsl"))
    plan = run_cli("compile", "graphs/demo.toml", "--emit", "plan", "-o", str(tmp_path / "demo.json"))
    assert wgsl.returncode == 0 and plan.returncode == 0, wgsl.stderr + plan.stderr
    assert c.wgsl == (tmp_path / "demo.wgsl").read_text()
    assert c.plan == json.loads((tmp_path / "demo.json").read_text())
    # A Graph compiles as its file does.
    assert volgraph.compile(volgraph.load_graph("graphs/demo.toml")).wgsl == c.wgsl


def test_errors_pickle_with_their_diagnostics() -> None:
    # Dask sends a worker's exception back pickled.
    with pytest.raises(volgraph.GraphError) as e:
        volgraph.compile(BROKEN / "out_of_range.toml")
    back = pickle.loads(pickle.dumps(e.value))
    assert type(back) is volgraph.GraphError
    assert str(back) == str(e.value) and back.diagnostics == e.value.diagnostics

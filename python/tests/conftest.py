"""Shared helpers: the repository, the CLI the renders are compared with, PNG reading."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

PYTHON_DIR = Path(__file__).resolve().parent.parent
REPO = PYTHON_DIR.parent


def volgraph_bin() -> Path:
    """The `volgraph` binary: $VOLGRAPH_BIN, else target/release/volgraph. Never built here."""
    path = Path(os.environ.get("VOLGRAPH_BIN", PYTHON_DIR / ".." / "target" / "release" / "volgraph")).resolve()
    if not path.is_file():
        message = f"no volgraph binary at {path}: run `cargo build --release` at the repository root, or set VOLGRAPH_BIN"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    return path


def run_cli(*args: str, env: dict[str, str] | None = None, cwd: Path = REPO) -> subprocess.CompletedProcess[str]:
    """Runs the CLI from the repository root; returns the finished process (not checked)."""
    return subprocess.run([str(volgraph_bin()), *args], cwd=cwd, capture_output=True, text=True, env=env, timeout=600)


def read_png(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        assert im.mode == "RGBA", f"{path}: {im.mode}"
        return np.asarray(im).copy()


def cli_render(
    graph: Path | str, out: Path, size: tuple[int, int] | None = None, sets: list[str] = (), budget: str | None = None
) -> np.ndarray:
    """`volgraph render GRAPH -o OUT [--size WxH] [--set ...] [--gpu-memory B]`, read back as (H, W, 4) uint8."""
    args = ["render", str(graph), "-o", str(out)]
    if budget is not None:
        args += ["--gpu-memory", budget]
    if size is not None:
        args += ["--size", f"{size[0]}x{size[1]}"]
    for s in sets:
        args += ["--set", s]
    p = run_cli(*args)
    assert p.returncode == 0, f"volgraph {' '.join(args)} failed:\n{p.stderr}"
    return read_png(out)


def max_diff(a: np.ndarray, b: np.ndarray) -> int:
    assert a.shape == b.shape, f"shapes differ: {a.shape} vs {b.shape}"
    return int(np.abs(a.astype(np.int16) - b.astype(np.int16)).max())


@pytest.fixture(autouse=True)
def at_repo_root(monkeypatch: pytest.MonkeyPatch) -> None:
    """Tests name files relative to the repository root, as the CLI's users do."""
    monkeypatch.chdir(REPO)

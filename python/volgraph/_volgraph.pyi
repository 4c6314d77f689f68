"""Type stubs of the native module (see volgraph/__init__.py for the public functions)."""

import os
from typing import Any

import numpy as np

from ._types import Diagnostic

class Graph:
    """A scene graph loaded from a graph file (``volgraph.load_graph``)."""

    @property
    def path(self) -> str:
        """The graph file's path, as given to ``load_graph``."""
    @property
    def nodes(self) -> list[dict[str, Any]]:
        """The nodes in id order: ``id``, ``kind``, ``label`` (or None), ``params``, ``inputs``."""
    @property
    def size(self) -> tuple[int, int]:
        """The image size ``(width, height)`` of the graph's ``[scene]``."""
    def set(self, assignment: str, value: Any = None) -> None:
        """Applies ``"2.opacity=0.3"``, or ``("2.opacity", 0.3)``, as ``--set``; ValueError when bad."""
    def to_toml(self) -> str:
        """The graph as graph-file (TOML) text."""
    def copy(self) -> Graph:
        """An independent copy."""
    def __copy__(self) -> Graph: ...
    def __deepcopy__(self, memo: Any) -> Graph: ...

def load_graph(path: str | os.PathLike[str], fill: dict[str, Any] | None = None) -> Graph:
    """Loads a graph file; GraphError (G001/G002) when it cannot be read or parsed.

    `fill` gives a case template's `${name}` placeholders their values, as a
    row of a `volgraph batch` cases table does; GraphError (E020) for one left unfilled.
    """

def check(graph: Graph | str | os.PathLike[str], no_data: bool = False) -> list[Diagnostic]: ...
def compile(graph: Graph | str | os.PathLike[str], no_data: bool = False) -> tuple[str, str]: ...
def render(
    graph: Graph | str | os.PathLike[str],
    size: tuple[int, int] | None = None,
    set: Any = None,
    volumes: list[tuple[Any, np.ndarray, np.ndarray, float, float, bool]] | None = None,
    gpu_memory: str | None = None,
) -> tuple[np.ndarray, list[str]]: ...
def clear_cache() -> None:
    """Empties the renderer's caches (volumes, textures, pipelines), keeping its device."""

def gpu() -> str:
    """The adapter the renderer draws with; GpuError without one."""

def _restore_graph(path: str, source: str | None, sets: list[str]) -> Graph: ...

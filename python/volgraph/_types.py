"""Records and exceptions of the volgraph package (the native module builds these)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class Diagnostic:
    """One problem volgraph found, as ``volgraph check`` reports it.

    ``line`` and ``column`` (1-based) are where the problem's span starts in
    ``file``, as the CLI prints them (``file:line:column``); None when the
    problem has no place in a file (e.g. an unreadable graph file).
    """

    code: str
    """Stable code, e.g. ``"E015"`` (see docs/diagnostics.md)."""
    message: str
    file: str
    """The file the problem is in (the graph file, or a node file), as volgraph names it."""
    line: int | None = None
    column: int | None = None
    node: int | None = None
    """The id of the node the problem concerns, if any."""
    notes: list[str] = field(default_factory=list)
    label: str = ""
    """The short text the CLI shows under the span (e.g. ``"missing file"``)."""

    def __str__(self) -> str:
        """The one-line form: ``error[E005]: node 2: message (file)``."""
        node = f"node {self.node}: " if self.node is not None else ""
        return f"error[{self.code}]: {node}{self.message} ({self.file})"


@dataclass
class Compiled:
    """A compiled graph: the validated WGSL shader and its plan."""

    wgsl: str
    plan: dict[str, Any]
    """The plan as ``volgraph compile --emit plan`` writes it (JSON, as dicts and lists)."""


class VolgraphError(Exception):
    """Base class of the errors volgraph raises for graphs, volumes and the GPU."""


class GraphError(VolgraphError):
    """The graph has problems; ``diagnostics`` lists each one.

    The message is the CLI's report: each problem with its code, node,
    ``file:line:column`` and the line it points at.
    """

    def __init__(self, message: str, diagnostics: list[Diagnostic] | tuple[Diagnostic, ...] = ()) -> None:
        super().__init__(message)
        self.diagnostics: list[Diagnostic] = list(diagnostics)


class VolumeError(VolgraphError):
    """A volume file cannot be loaded; the message starts with the file, ``path`` is it."""

    def __init__(self, message: str, path: str | None = None) -> None:
        super().__init__(message)
        self.path = path


class GpuError(VolgraphError):
    """No GPU adapter (the message says which package gives a software one), or a device or GPU error."""


class CoarserLevelWarning(UserWarning):
    """A volume was drawn at a coarser level than its file (halved along some
    axes) to fit the GPU memory budget or the GPU's 3D texture limit; the
    message names the volume, the level and why."""

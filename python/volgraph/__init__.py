"""volgraph from Python: load, check, compile and render scene graphs.

A thin layer over the native module ``volgraph._volgraph``, which calls the
volgraph library exactly as the ``volgraph`` command does::

    import volgraph
    g = volgraph.load_graph("graphs/demo.toml")
    g.set("2.opacity", 0.3)
    rgba = volgraph.render(g, size=(256, 256))   # (256, 256, 4) uint8

Errors are ``VolgraphError`` subclasses: ``GraphError`` (with
``.diagnostics``), ``VolumeError`` and ``GpuError``; bad arguments (an
unknown ``volumes`` key, a malformed assignment) raise ``ValueError`` or
``TypeError``.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterable, Mapping
from typing import Any, Union

import numpy as np

from . import _volgraph
from ._types import Compiled, CoarserLevelWarning, Diagnostic, GpuError, GraphError, VolgraphError, VolumeError
from ._volgraph import Graph, clear_cache, gpu, load_graph

__all__ = [
    "CoarserLevelWarning",
    "Compiled",
    "Diagnostic",
    "GpuError",
    "Graph",
    "GraphError",
    "VolgraphError",
    "VolumeError",
    "check",
    "clear_cache",
    "compile",
    "gpu",
    "load_graph",
    "render",
]

GraphLike = Union[Graph, str, "os.PathLike[str]"]
"""A ``Graph``, or the path of a graph file to load."""


def check(graph: GraphLike, no_data: bool = False) -> list[Diagnostic]:
    """Every problem ``volgraph check`` finds in the graph; ``[]`` when it is fine.

    With ``no_data`` the volume and table files need not exist (the shader
    does not depend on the data), as ``volgraph check --no-data``.
    """
    return _volgraph.check(graph, no_data)


def compile(graph: GraphLike, no_data: bool = False) -> Compiled:  # noqa: A001 (the CLI's name)
    """Compiles the graph as ``volgraph compile`` does.

    Returns the validated WGSL (``.wgsl``) and the plan (``.plan``, the
    JSON of ``--emit plan`` as dicts). Raises ``GraphError`` on problems.
    """
    wgsl, plan = _volgraph.compile(graph, no_data)
    return Compiled(wgsl=wgsl, plan=json.loads(plan))


def render(
    graph: GraphLike,
    size: tuple[int, int] | None = None,
    set: Mapping[str, Any] | Iterable[str] | str | None = None,  # noqa: A002 (the CLI's --set)
    volumes: Mapping[int | str, Any] | None = None,
    gpu_memory: int | str | None = None,
) -> np.ndarray:
    """Renders the graph as ``volgraph render`` does; returns RGBA pixels.

    The result has shape ``(height, width, 4)`` and dtype uint8, the first
    row being the top of the image: the bytes of the CLI's PNG.

    ``size``: ``(width, height)``; default the graph's ``[scene] size``.
    ``set``: ``{"2.opacity": 0.3, "camera.eye": [0, -500, 0]}`` or
    ``["2.opacity=0.3", ...]``, applied (to a copy) before rendering, as
    ``--set``.
    ``volumes``: volumes held in memory instead of read from the nodes'
    files, keyed by a volume node's id (int) or label (str). Each value is
    ``(array, affine)`` or a nibabel image. ``array`` is 3D, indexed
    ``[i, j, k]`` as nibabel's ``img.get_fdata()`` gives it, of dtype
    (u)int8, (u)int16, (u)int32, float32 or float64, in any memory order;
    ``affine`` is the 4×4 voxel → RAS+ world (mm) matrix, nibabel's
    ``img.affine``. The node's ``file`` need not exist. A nibabel image
    is taken as the NIfTI loader reads its file: stored values with the
    header's scaling, and a label intent. Raises ``ValueError`` for a key
    naming no volume node, a non-3D array, an affine that is not 4×4 or an
    unsupported dtype.

    ``gpu_memory``: the GPU memory the case may take, in bytes or as the
    CLI's ``--gpu-memory`` takes it (``"512M"``, ``"2G"``). A case over it
    is drawn with its largest volumes at coarser levels, each named in a
    ``CoarserLevelWarning``; one that cannot fit at any level raises
    ``GpuError`` naming what it needs.

    Renders share one renderer per process (a lock serialises them; the GIL
    is released while drawing). It keeps volumes read from files and their
    GPU textures for later renders; ``clear_cache()`` drops them.
    """
    vols = [_volume_arg(key, value) for key, value in (volumes or {}).items()]
    if size is not None and len(size) != 2:
        raise ValueError(f"size {size!r}: expected (width, height)")
    wh = None if size is None else (int(size[0]), int(size[1]))
    if isinstance(gpu_memory, bool) or not isinstance(gpu_memory, (int, str, type(None))):
        raise ValueError(f"gpu_memory {gpu_memory!r}: expected bytes (int) or a size such as '512M'")
    budget = None if gpu_memory is None else str(gpu_memory)
    rgba, notices = _volgraph.render(graph, wh, set, vols, budget)
    for notice in notices:
        warnings.warn(notice, CoarserLevelWarning, stacklevel=2)
    return rgba


def _volume_arg(key: int | str, value: Any) -> tuple[Any, np.ndarray, np.ndarray, float, float, bool]:
    """``(key, array, affine, slope, intercept, label_intent)`` for the native render."""
    slope, intercept, label = 1.0, 0.0, False
    if hasattr(value, "affine") and (hasattr(value, "dataobj") or hasattr(value, "get_fdata")):
        affine = value.affine
        if affine is None:
            raise ValueError(f"volumes[{key!r}]: the image has no affine")
        proxy = getattr(value, "dataobj", None)
        if proxy is not None and hasattr(proxy, "get_unscaled"):
            # A file-backed image: its stored values and scaling, as the NIfTI loader reads them.
            data = proxy.get_unscaled()
            slope = float(getattr(proxy, "slope", 1.0))
            intercept = float(getattr(proxy, "inter", 0.0))
        elif proxy is not None:
            data = np.asanyarray(proxy)
        else:
            data = value.get_fdata()
        header = getattr(value, "header", None)
        if header is not None and hasattr(header, "get_intent"):
            label = header.get_intent()[0] == "label"
    elif isinstance(value, (tuple, list)) and len(value) == 2:
        data, affine = value
    else:
        raise ValueError(f"volumes[{key!r}]: expected (array, affine) or a nibabel image, not {type(value).__name__}")
    data = np.asarray(data)
    if not data.dtype.isnative:
        data = data.astype(data.dtype.newbyteorder("="))
    affine = np.asarray(affine, dtype=np.float64)
    return key, data, affine, slope, intercept, label

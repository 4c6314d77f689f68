#!/usr/bin/env python3
"""Peer benchmark: volgraph against VTK's vtkGPUVolumeRayCastMapper, equal work.

    python3 scripts/bench_vs_vtk.py [--rounds 3] [--frames 5] [--size 256]
                                    [--volgraph PATH] [--backend egl|osmesa]

The case (also committed as benches/vtk_equal_work.toml): the MNI ICBM152 T1
(data/mni_icbm152_t1.nii.gz), SIZE x SIZE pixels, perspective from above the
head (eye on +z, 647 mm above the volume's centre, looking at the centre,
up = +y = anterior, vertical field of view 30 degrees), sample distance 0.5 mm,
trilinear interpolation, headlight Phong shading with the same coefficients in
both, one ramp transfer function (opacity 0 up to 30 % of the value range,
then linear to 0.6 at the maximum; colour black -> white across the range),
opacity unit distance 1 mm, early ray termination at VTK's threshold
(alpha > 1 - 1/255), black background.

What it does:
  1. creates a venv (default target/vtk-venv, reused) with vtk==VTK_VERSION and
     re-runs itself in it; checks the system libraries VTK needs to render
     offscreen (EGL through Mesa's llvmpipe by default) and probes that VTK
     can render, failing with the apt-get line to run if not;
  2. writes the volgraph graph into target/bench_vs_vtk/ and sets up the same
     scene in VTK (the NIfTI sform as the volume's user matrix, so both use
     RAS world millimetres);
  3. times frames in interleaved rounds: VTK Render() + readback
     (vtkWindowToImageFilter) for FRAMES frames, then `volgraph bench GRAPH
     --frames FRAMES --json` (its median_frame_ms: render + readback), and so
     on for ROUNDS rounds;
  4. writes target/bench_vs_vtk/{vtk,volgraph,diff}.png and prints how far the
     two images differ;
  5. prints a summary and a line for README.md.

Frame-time medians are the middle element of the sorted list (the upper of
the two middle ones for an even count), as `volgraph bench` computes its own.
Exit status: 0 done, 1 a measurement or render failed, 2 usage / setup (venv,
missing system packages, VTK cannot render offscreen, volgraph binary missing).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

VTK_VERSION = "9.7.2"
REPO = Path(__file__).resolve().parent.parent
DATA = REPO / "data" / "mni_icbm152_t1.nii.gz"
COMMITTED_GRAPH = REPO / "benches" / "vtk_equal_work.toml"
IN_VENV_ENV = "VOLGRAPH_BENCH_VS_VTK_IN_VENV"

# The equal-work case. Both renderers get exactly these numbers.
EYE_DISTANCE_MM = 647.0
FOV_Y_DEG = 30.0
STEP_MM = 0.5
OPACITY_UNIT_MM = 1.0
TF_OPACITY_START = 0.3  # fraction of the value range where opacity starts rising
TF_OPACITY_MAX = 0.6  # opacity at the maximum value
AMBIENT, DIFFUSE, SPECULAR, POWER = 0.3, 0.7, 0.2, 10.0
# VTK's GPU ray caster stops a ray once alpha > 1 - 1/255 (g_opacityThreshold);
# volgraph's front-to-back compositor is given the same threshold.
ERT = 1.0 - 1.0 / 255.0

# System libraries per VTK offscreen backend (Debian 12 package names).
BACKENDS = {
    "egl": {
        "window": "vtkEGLRenderWindow",
        "apt": "apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri",
        "libs": [
            ("libEGL.so.1", "libegl1"),
            ("libEGL_mesa.so.0", "libegl-mesa0"),
            ("dri/swrast_dri.so", "libgl1-mesa-dri"),
        ],
    },
    "osmesa": {
        "window": "vtkOSOpenGLRenderWindow",
        "apt": "apt-get install -y libosmesa6",
        "libs": [("libOSMesa.so.8", "libosmesa6")],
    },
}
LIB_DIRS = ["/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib64", "/usr/lib"]


def say(msg: str = "") -> None:
    print(msg, flush=True)


def fail(msg: str, code: int = 2) -> None:
    print(f"bench_vs_vtk: error: {msg}", file=sys.stderr, flush=True)
    sys.exit(code)


def median(xs: list[float]) -> float:
    """The same median as `volgraph bench` (sorted[n // 2])."""
    s = sorted(xs)
    return s[len(s) // 2]


# --------------------------------------------------------------------------- venv


def venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def ensure_venv_and_reexec(args: argparse.Namespace, argv: list[str]) -> None:
    """Create/reuse the venv with the pinned VTK, then run this script in it."""
    venv = Path(args.venv).resolve()
    py = venv_python(venv)
    if not py.exists():
        say(f"creating venv {venv}")
        r = subprocess.run([sys.executable, "-m", "venv", str(venv)])
        if r.returncode != 0 or not py.exists():
            fail(f"could not create a venv at {venv} with {sys.executable} -m venv "
                 "(on Debian: apt-get install -y python3-venv)")
    probe = subprocess.run([str(py), "-c", "import vtkmodules, numpy; print(vtkmodules.__version__)"],
                           capture_output=True, text=True)
    have = probe.stdout.strip() if probe.returncode == 0 else None
    if have != VTK_VERSION:
        say(f"installing vtk=={VTK_VERSION} and numpy into {venv} (found: {have or 'none'})")
        r = subprocess.run([str(py), "-m", "pip", "install", "--quiet", f"vtk=={VTK_VERSION}", "numpy"])
        if r.returncode != 0:
            fail(f"pip could not install vtk=={VTK_VERSION} into {venv}")
    env = dict(os.environ)
    env[IN_VENV_ENV] = str(venv)
    os.execve(str(py), [str(py), str(Path(__file__).resolve()), *argv], env)


# --------------------------------------------------------------------------- checks


def find_lib(name: str) -> str | None:
    for d in LIB_DIRS:
        p = Path(d) / name
        if p.exists():
            return str(p)
    return None


def check_system_libs(backend: str) -> None:
    b = BACKENDS[backend]
    missing = [(lib, pkg) for lib, pkg in b["libs"] if find_lib(lib) is None]
    if missing:
        what = ", ".join(f"{lib} (package {pkg})" for lib, pkg in missing)
        fail(f"VTK cannot render offscreen with {backend}: missing {what}.\n"
             f"  Install them with:\n    {b['apt']}\n"
             f"  (other backend: --backend {'osmesa' if backend == 'egl' else 'egl'})")


PROBE = r"""
import sys
from vtkmodules.vtkRenderingCore import vtkRenderWindow, vtkRenderer
import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (the OpenGL factory overrides)
rw = vtkRenderWindow()
rw.SetOffScreenRendering(1)
rw.SetSize(16, 16)
rw.AddRenderer(vtkRenderer())
rw.Render()
caps = rw.ReportCapabilities() or ""
print("WINDOW", rw.GetClassName())
for line in caps.splitlines():
    if "renderer string" in line or "version string" in line or "vendor string" in line:
        print("CAP", line.strip())
"""


def probe_vtk(backend: str) -> dict[str, str]:
    """Render one tiny frame in a child process (a failing backend can abort the process)."""
    env = dict(os.environ, VTK_DEFAULT_OPENGL_WINDOW=BACKENDS[backend]["window"])
    try:
        r = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=180)
    except subprocess.TimeoutExpired:
        fail(f"VTK's offscreen probe ({backend}) did not finish in 180 s")
    info: dict[str, str] = {}
    for line in r.stdout.splitlines():
        if line.startswith("WINDOW "):
            info["window"] = line[7:].strip()
        elif line.startswith("CAP "):
            k, _, v = line[4:].partition(":")
            info[k.strip()] = v.strip()
    renderer = info.get("OpenGL renderer string")
    if r.returncode != 0 or not renderer:
        tail = "\n    ".join(re.sub(r"\x1b\[[0-9;]*m", "", r.stdout + r.stderr).strip().splitlines()[-15:])
        how = f"killed by signal {-r.returncode}" if r.returncode < 0 else f"exit {r.returncode}"
        fail(f"VTK {VTK_VERSION} cannot render offscreen with {backend} "
             f"({BACKENDS[backend]['window']}, probe {how}).\n"
             f"  Install the system packages it needs:\n    {BACKENDS[backend]['apt']}\n"
             f"  or try --backend {'osmesa' if backend == 'egl' else 'egl'} "
             f"({BACKENDS['osmesa' if backend == 'egl' else 'egl']['apt']}).\n"
             f"  Probe output:\n    {tail}")
    if info.get("window") != BACKENDS[backend]["window"]:
        fail(f"asked VTK for {BACKENDS[backend]['window']} but it made {info.get('window')}")
    return info


def is_software(name: str) -> bool:
    n = name.lower()
    return any(s in n for s in ("llvmpipe", "lavapipe", "softpipe", "swiftshader", "software", "cpu"))


# --------------------------------------------------------------------------- the case


def graph_text(volume_path: str, size: int, centre: tuple[float, float, float]) -> str:
    cx, cy, cz = centre
    ez = cz + EYE_DISTANCE_MM
    a0 = TF_OPACITY_START
    return f"""\
# Equal-work case for the peer benchmark against VTK's vtkGPUVolumeRayCastMapper
# (scripts/bench_vs_vtk.py writes this graph and renders the same scene with VTK).
# MNI ICBM152 T1 seen from above: eye on +z {EYE_DISTANCE_MM:g} mm from the volume's
# centre, up = +y (anterior), 30 degree vertical field of view; 0.5 mm steps;
# trilinear; headlight Phong; one ramp TF over the value range 0..255 (opacity 0 up
# to 30 %, then linear to {TF_OPACITY_MAX:g} at 255; colour black -> white);
# opacity unit 1 mm; rays stop at alpha > 1 - 1/255 (VTK's threshold).

[scene]
size = [{size}, {size}]
background = [0.0, 0.0, 0.0, 1.0]
step = {STEP_MM!r}
step_unit = "mm"
opacity_unit = {OPACITY_UNIT_MM!r}

[camera]
projection = "perspective"
eye = [{cx!r}, {cy!r}, {ez!r}]
target = [{cx!r}, {cy!r}, {cz!r}]
up = [0.0, 1.0, 0.0]
fov_y = {FOV_Y_DEG!r}

[[node]]
id = 1
kind = "volume"
label = "MNI T1"
params = {{ file = "{volume_path}", modality = "mr-t1", interpolation = "linear" }}

[[node]]
id = 2
kind = "classify.lut1d"
inputs = {{ in = 1 }}
[node.params]
# x across the window (0..255): opacity 0 up to x = {a0!r}, then linear to {TF_OPACITY_MAX!r}
tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [{a0!r}, {a0!r}, {a0!r}, {a0!r}, 0.0], [1.0, 1.0, 1.0, 1.0, {TF_OPACITY_MAX!r}]]
window_center = 127.5
window_width = 255.0
opacity = 1.0

[[node]]
id = 3
kind = "shade.phong"
inputs = {{ in = 2 }}
params = {{ ambient = {AMBIENT!r}, diffuse = {DIFFUSE!r}, specular = {SPECULAR!r}, shininess = {POWER!r}, light = "headlight", gradient = "central" }}

[[node]]
id = 4
kind = "combine.linear"
inputs = {{ in = [3] }}

[[node]]
id = 5
kind = "composite.front_to_back"
inputs = {{ in = 4 }}
params = {{ ert = {ERT:.6f} }}
"""


class VtkScene:
    """The equal-work case in VTK, rendered offscreen; kept alive across rounds."""

    def __init__(self, size: int):
        from vtkmodules.vtkCommonCore import vtkVersion
        from vtkmodules.vtkCommonMath import vtkMatrix4x4
        from vtkmodules.vtkIOImage import vtkNIFTIImageReader
        from vtkmodules.vtkRenderingCore import (vtkColorTransferFunction, vtkRenderer, vtkRenderWindow,
                                                 vtkVolume, vtkVolumeProperty, vtkWindowToImageFilter)
        from vtkmodules.vtkCommonDataModel import vtkPiecewiseFunction
        from vtkmodules.vtkRenderingVolume import vtkGPUVolumeRayCastMapper
        import vtkmodules.vtkRenderingOpenGL2  # noqa: F401
        import vtkmodules.vtkRenderingVolumeOpenGL2  # noqa: F401

        self.version = vtkVersion.GetVTKVersion()
        reader = vtkNIFTIImageReader()
        reader.SetFileName(str(DATA))
        reader.Update()
        img = reader.GetOutput()
        lo, hi = img.GetScalarRange()
        self.value_range = (lo, hi)
        self.dims = img.GetDimensions()
        # The file's sform (else qform) maps the reader's data coordinates to
        # RAS world mm, as volgraph places the volume.
        m = reader.GetSFormMatrix() or reader.GetQFormMatrix()
        user = vtkMatrix4x4()
        if m is not None:
            user.DeepCopy(m)
        self.matrix = [[user.GetElement(i, j) for j in range(4)] for i in range(4)]

        mapper = vtkGPUVolumeRayCastMapper()
        mapper.SetInputConnection(reader.GetOutputPort())
        mapper.SetBlendModeToComposite()
        mapper.AutoAdjustSampleDistancesOff()  # else it samples at the voxel spacing
        mapper.LockSampleDistanceToInputSpacingOff()
        mapper.SetSampleDistance(STEP_MM)
        mapper.SetImageSampleDistance(1.0)
        mapper.SetUseJittering(0)

        opacity = vtkPiecewiseFunction()
        opacity.AddPoint(lo, 0.0)
        opacity.AddPoint(lo + TF_OPACITY_START * (hi - lo), 0.0)
        opacity.AddPoint(hi, TF_OPACITY_MAX)
        colour = vtkColorTransferFunction()
        colour.AddRGBPoint(lo, 0.0, 0.0, 0.0)
        colour.AddRGBPoint(hi, 1.0, 1.0, 1.0)
        prop = vtkVolumeProperty()
        prop.SetScalarOpacity(opacity)
        prop.SetColor(colour)
        prop.SetInterpolationTypeToLinear()
        prop.SetScalarOpacityUnitDistance(OPACITY_UNIT_MM)
        prop.ShadeOn()
        prop.SetAmbient(AMBIENT)
        prop.SetDiffuse(DIFFUSE)
        prop.SetSpecular(SPECULAR)
        prop.SetSpecularPower(POWER)

        volume = vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(prop)
        volume.SetUserMatrix(user)
        b = volume.GetBounds()  # world bounds of the voxel centres
        self.bounds = b
        self.centre = ((b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2)

        ren = vtkRenderer()
        ren.SetBackground(0.0, 0.0, 0.0)
        ren.AddVolume(volume)
        cam = ren.GetActiveCamera()
        cx, cy, cz = self.centre
        cam.SetFocalPoint(cx, cy, cz)
        cam.SetPosition(cx, cy, cz + EYE_DISTANCE_MM)
        cam.SetViewUp(0.0, 1.0, 0.0)
        cam.SetViewAngle(FOV_Y_DEG)  # vertical (UseHorizontalViewAngle is off)
        ren.ResetCameraClippingRange()
        # The renderer's automatic light is a headlight of intensity 1: VTK's
        # "default lighting" path (light at the eye, two-sided), like volgraph's headlight.

        rw = vtkRenderWindow()
        rw.SetOffScreenRendering(1)
        rw.SetMultiSamples(0)
        rw.SetSize(size, size)
        rw.AddRenderer(ren)

        grab = vtkWindowToImageFilter()
        grab.SetInput(rw)
        grab.SetInputBufferTypeToRGBA()
        grab.ReadFrontBufferOff()
        grab.ShouldRerenderOff()  # we call Render() ourselves, once per frame

        self.mapper, self.ren, self.rw, self.grab, self.cam = mapper, ren, rw, grab, cam
        t = time.perf_counter()
        self.frame()  # first frame: shader build, texture upload
        self.first_frame_ms = (time.perf_counter() - t) * 1000.0
        self.window_class = rw.GetClassName()
        caps = rw.ReportCapabilities() or ""
        self.gl = {}
        for line in caps.splitlines():
            k, _, v = line.partition(":")
            if "string" in k:
                self.gl[k.strip()] = v.strip()
        self.renderer_string = self.gl.get("OpenGL renderer string", "?")
        self.near_far = cam.GetClippingRange()

    def frame(self) -> None:
        self.rw.Render()
        self.grab.Modified()
        self.grab.Update()  # glReadPixels: waits for the frame

    def time_frames(self, n: int) -> list[float]:
        out = []
        for _ in range(n):
            t = time.perf_counter()
            self.frame()
            out.append((time.perf_counter() - t) * 1000.0)
        return out

    def write_png(self, path: Path) -> None:
        from vtkmodules.vtkIOImage import vtkPNGWriter
        self.frame()
        w = vtkPNGWriter()
        w.SetFileName(str(path))
        w.SetInputConnection(self.grab.GetOutputPort())
        w.Write()


# --------------------------------------------------------------------------- volgraph


def run_volgraph(cmd: list[str], what: str) -> subprocess.CompletedProcess:
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"{what} failed (exit {r.returncode}): {' '.join(cmd)}\n{r.stderr.strip()}", 1)
    return r


def volgraph_bench(volgraph: str, graph: Path, frames: int) -> dict:
    cmd = [volgraph, "bench", str(graph), "--frames", str(frames), "--json"]
    t = time.perf_counter()
    r = run_volgraph(cmd, "volgraph bench")
    wall = time.perf_counter() - t
    try:
        report = json.loads(r.stdout)
    except json.JSONDecodeError as e:
        fail(f"volgraph bench --json printed no JSON ({e}):\n{r.stdout[:2000]}", 1)
    if report.get("median_frame_ms") is None:
        fail(f"volgraph bench gave no median_frame_ms: {r.stdout[:2000]}", 1)
    report["_wall_s"] = wall
    return report


# --------------------------------------------------------------------------- images


def read_png(path: Path):
    """RGBA uint8 array, top row first."""
    import numpy as np
    from vtkmodules.vtkIOImage import vtkPNGReader
    from vtkmodules.util.numpy_support import vtk_to_numpy
    r = vtkPNGReader()
    r.SetFileName(str(path))
    r.Update()
    img = r.GetOutput()
    w, h, _ = img.GetDimensions()
    a = vtk_to_numpy(img.GetPointData().GetScalars()).reshape(h, w, -1)[::-1]  # VTK rows are bottom-up
    if a.shape[2] == 3:
        a = np.concatenate([a, np.full((h, w, 1), 255, a.dtype)], axis=2)
    return a


def write_png(path: Path, rgba) -> None:
    import numpy as np
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkIOImage import vtkPNGWriter
    from vtkmodules.util.numpy_support import numpy_to_vtk
    h, w, c = rgba.shape
    img = vtkImageData()
    img.SetDimensions(w, h, 1)
    arr = numpy_to_vtk(np.ascontiguousarray(rgba[::-1]).reshape(-1, c), deep=True)
    img.GetPointData().SetScalars(arr)
    wr = vtkPNGWriter()
    wr.SetFileName(str(path))
    wr.SetInputData(img)
    wr.Write()


def compare_images(a_path: Path, b_path: Path, diff_path: Path) -> dict:
    import numpy as np
    a = read_png(a_path)[:, :, :3].astype(np.int16)
    b = read_png(b_path)[:, :, :3].astype(np.int16)
    if a.shape != b.shape:
        fail(f"image sizes differ: {a_path} {a.shape[1]}x{a.shape[0]}, {b_path} {b.shape[1]}x{b.shape[0]}", 1)
    d = np.abs(a - b)
    lum_a, lum_b = a.mean(axis=2), b.mean(axis=2)

    def bbox(lum, thr=8):
        ys, xs = np.nonzero(lum > thr)
        if len(xs) == 0:
            return None
        return [int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())]

    fg = (lum_a > 8) | (lum_b > 8)
    vis = np.clip(d * 4, 0, 255).astype(np.uint8)
    write_png(diff_path, np.concatenate([vis, np.full(vis.shape[:2] + (1,), 255, np.uint8)], axis=2))
    return {
        "mean_abs": [round(float(x), 2) for x in d.reshape(-1, 3).mean(axis=0)],
        "max_abs": [int(x) for x in d.reshape(-1, 3).max(axis=0)],
        "mean_abs_in_head": [round(float(x), 2) for x in d[fg].mean(axis=0)] if fg.any() else None,
        "pixels_over_16": int((d.max(axis=2) > 16).sum()),
        "pixels_over_32": int((d.max(axis=2) > 32).sum()),
        "pixels": int(d.shape[0] * d.shape[1]),
        "mean_value": {"a": round(float(lum_a.mean()), 2), "b": round(float(lum_b.mean()), 2)},
        "mean_value_in_head": {"a": round(float(lum_a[fg].mean()), 2), "b": round(float(lum_b[fg].mean()), 2)}
        if fg.any() else None,
        "bbox": {"a": bbox(lum_a), "b": bbox(lum_b)},
    }


# --------------------------------------------------------------------------- main


def default_volgraph() -> str:
    target = os.environ.get("CARGO_TARGET_DIR")
    base = Path(target) if target else REPO / "target"
    return str(base / "release" / "volgraph")


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="See the module docstring (head of this file) for the case.")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds (VTK, then volgraph), default 3")
    p.add_argument("--frames", type=int, default=5, help="timed frames per renderer per round, default 5")
    p.add_argument("--warmup", type=int, default=2, help="untimed VTK frames before the first round, default 2 "
                   "(volgraph bench renders its own warm-up frame every round)")
    p.add_argument("--size", type=int, default=256, help="image width = height in pixels, default 256")
    p.add_argument("--volgraph", default=default_volgraph(),
                   help="the volgraph binary (default $CARGO_TARGET_DIR/release/volgraph or target/release/volgraph; "
                        "build it with cargo build --release)")
    p.add_argument("--backend", choices=sorted(BACKENDS), default="egl",
                   help="VTK's offscreen OpenGL: egl (Mesa llvmpipe through EGL, default) or osmesa")
    p.add_argument("--venv", default=str(REPO / "target" / "vtk-venv"), help="venv for VTK (default target/vtk-venv)")
    p.add_argument("--out", default=str(REPO / "target" / "bench_vs_vtk"),
                   help="where the graph, images and results.json go (default target/bench_vs_vtk)")
    a = p.parse_args(argv)
    if a.rounds < 1 or a.frames < 1 or a.warmup < 0 or a.size < 16:
        p.error("--rounds and --frames must be at least 1, --warmup at least 0, --size at least 16")
    return a


def main() -> None:
    argv = sys.argv[1:]
    args = parse_args(argv)
    if os.environ.get(IN_VENV_ENV) is None:
        ensure_venv_and_reexec(args, argv)  # does not return
        return

    volgraph = shutil.which(args.volgraph) or args.volgraph
    if not Path(volgraph).is_file():
        fail(f"no volgraph binary at {args.volgraph}: build it (cargo build --release) or pass --volgraph PATH")
    if not DATA.exists():
        fail(f"missing {DATA}")

    check_system_libs(args.backend)
    probe = probe_vtk(args.backend)
    os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = BACKENDS[args.backend]["window"]

    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)

    say(f"VTK {VTK_VERSION}: offscreen through {probe['window']} ({args.backend}); "
        f"OpenGL renderer: {probe['OpenGL renderer string']}")
    vtk_scene = VtkScene(args.size)
    if vtk_scene.version != VTK_VERSION:
        fail(f"the venv has VTK {vtk_scene.version}, not {VTK_VERSION}")
    vtk_sw = is_software(vtk_scene.renderer_string)
    say(f"  {'software (Mesa llvmpipe, CPU)' if 'llvmpipe' in vtk_scene.renderer_string.lower() else ('software' if vtk_sw else 'HARDWARE')} "
        f"OpenGL: {vtk_scene.renderer_string}; {vtk_scene.gl.get('OpenGL version string', '?')}")
    say(f"  volume {vtk_scene.dims[0]}x{vtk_scene.dims[1]}x{vtk_scene.dims[2]}, values {vtk_scene.value_range[0]:g}..{vtk_scene.value_range[1]:g}, "
        f"world bounds (voxel centres) x {vtk_scene.bounds[0]:g}..{vtk_scene.bounds[1]:g}, "
        f"y {vtk_scene.bounds[2]:g}..{vtk_scene.bounds[3]:g}, z {vtk_scene.bounds[4]:g}..{vtk_scene.bounds[5]:g} mm; "
        f"centre {tuple(round(c, 3) for c in vtk_scene.centre)}")
    lo, hi = vtk_scene.value_range
    if (lo, hi) != (0.0, 255.0):
        fail(f"the graph's window assumes the value range 0..255; this file has {lo:g}..{hi:g}")

    # The graph: target copy (paths relative to it) and the committed copy's check.
    graph = out / "vtk_equal_work.toml"
    rel = os.path.relpath(DATA, out)
    graph.write_text(graph_text(rel, args.size, vtk_scene.centre))
    committed_expected = graph_text(os.path.relpath(DATA, COMMITTED_GRAPH.parent), 256, vtk_scene.centre)
    if not COMMITTED_GRAPH.exists() or COMMITTED_GRAPH.read_text() != committed_expected:
        say(f"NOTE: {COMMITTED_GRAPH.relative_to(REPO)} differs from the case this script renders "
            f"(at 256x256); the expected text is in {out / 'vtk_equal_work.committed.toml'}")
        (out / "vtk_equal_work.committed.toml").write_text(committed_expected)

    # Images first (also a check that volgraph runs at all).
    vtk_png, vg_png, diff_png = out / "vtk.png", out / "volgraph.png", out / "diff.png"
    vtk_scene.write_png(vtk_png)
    run_volgraph([volgraph, "render", str(graph), "-o", str(vg_png)], "volgraph render")

    # Interleaved rounds.
    say(f"\nwarm-up: {args.warmup} VTK frame(s); then {args.rounds} round(s) of {args.frames} frames each, "
        f"VTK then volgraph, {args.size}x{args.size}")
    vtk_scene.time_frames(args.warmup)
    rounds = []
    for i in range(args.rounds):
        load = os.getloadavg()[0]
        vt = vtk_scene.time_frames(args.frames)
        vg = volgraph_bench(volgraph, graph, args.frames)
        r = {"round": i + 1, "load_1min": round(load, 2), "vtk_frames_ms": [round(x, 1) for x in vt],
             "vtk_median_ms": round(median(vt), 1), "volgraph_median_ms": round(vg["median_frame_ms"], 1),
             "volgraph_pipeline_ms": vg.get("pipeline_ms"), "volgraph_device": vg.get("device"),
             "volgraph_bench_wall_s": round(vg["_wall_s"], 1)}
        r["ratio"] = round(r["vtk_median_ms"] / r["volgraph_median_ms"], 3)
        rounds.append(r)
        say(f"  round {i + 1} (load {load:.2f}): VTK {r['vtk_median_ms']:.1f} ms "
            f"(frames {', '.join(f'{x:.0f}' for x in vt)}), volgraph {r['volgraph_median_ms']:.1f} ms "
            f"(median of {args.frames}; bench run {vg['_wall_s']:.0f} s), VTK/volgraph {r['ratio']:.3f}")

    vtk_med = median([r["vtk_median_ms"] for r in rounds])
    vg_med = median([r["volgraph_median_ms"] for r in rounds])
    vtk_all = median([x for r in rounds for x in r["vtk_frames_ms"]])
    ratio = vtk_med / vg_med
    device = rounds[0]["volgraph_device"] or "?"
    vg_sw = is_software(device)
    diff = compare_images(vtk_png, vg_png, diff_png)

    date = datetime.date.today().isoformat()
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    ncpu = os.cpu_count()
    faster = "volgraph faster" if ratio > 1 else "VTK faster"

    say("\n=== summary ===")
    say(f"date / machine:   {date}, {ncpu} CPUs ({cpu}), load now {os.getloadavg()[0]:.2f}")
    say(f"VTK:              {vtk_scene.version}, vtkGPUVolumeRayCastMapper, {vtk_scene.window_class}; "
        f"OpenGL renderer {vtk_scene.renderer_string} ({'software' if vtk_sw else 'hardware'})")
    say(f"volgraph:         {volgraph}; device {device} ({'software' if vg_sw else 'hardware'})")
    if vtk_sw != vg_sw:
        say("WARNING:          one renderer is on a GPU and the other on the CPU: the ratio compares devices, not ray casters")
    say(f"case:             {DATA.relative_to(REPO)}, {args.size}x{args.size}, step {STEP_MM} mm, trilinear, "
        f"Phong {AMBIENT}/{DIFFUSE}/{SPECULAR}/{POWER:g}, ramp TF 0 to {TF_OPACITY_START:.0%} then to {TF_OPACITY_MAX}, "
        f"unit distance {OPACITY_UNIT_MM} mm, graph {graph}")
    say(f"first frame:      VTK {vtk_scene.first_frame_ms:.0f} ms (shader build, upload; not timed below); "
        f"volgraph pipeline {rounds[0]['volgraph_pipeline_ms'] or 0:.0f} ms (bench's pipeline_ms, round 1)")
    say(f"rounds:           {args.rounds} x {args.frames} frames, interleaved (VTK, then volgraph)")
    for r in rounds:
        say(f"  round {r['round']}: VTK {r['vtk_median_ms']:.1f} ms {r['vtk_frames_ms']}  "
            f"volgraph {r['volgraph_median_ms']:.1f} ms  ratio {r['ratio']:.3f}  (load {r['load_1min']})")
    say(f"median frame:     VTK {vtk_med:.1f} ms (all {args.rounds * args.frames} VTK frames: {vtk_all:.1f} ms), "
        f"volgraph {vg_med:.1f} ms (medians of the per-round medians)")
    say(f"ratio VTK / volgraph: {ratio:.3f} ({faster}; above 1 = volgraph faster)")
    say(f"images:           {vtk_png}, {vg_png}, diff x4 {diff_png}")
    say(f"  |VTK - volgraph| per channel (R, G, B of 255): mean {diff['mean_abs']}, max {diff['max_abs']}; "
        f"in the head (either image > 8) mean {diff['mean_abs_in_head']}; "
        f"pixels off by > 16: {diff['pixels_over_16']}, > 32: {diff['pixels_over_32']} of {diff['pixels']}")
    say(f"  mean value (grey): VTK {diff['mean_value']['a']}, volgraph {diff['mean_value']['b']}; "
        f"in the head VTK {diff['mean_value_in_head']['a'] if diff['mean_value_in_head'] else '-'}, "
        f"volgraph {diff['mean_value_in_head']['b'] if diff['mean_value_in_head'] else '-'}")
    say(f"  head bbox (x0, y0, x1, y1; pixels > 8): VTK {diff['bbox']['a']}, volgraph {diff['bbox']['b']}")
    readme = (f"{date}, {args.size}², {args.rounds}×{args.frames} frames interleaved, VTK {vtk_scene.version} "
              f"({vtk_scene.renderer_string}) vs volgraph ({device}): VTK {vtk_med:.0f} ms, volgraph {vg_med:.0f} ms, "
              f"**ratio VTK / volgraph {ratio:.2f}**; per round "
              + ", ".join(f"{r['vtk_median_ms']:.0f} / {r['volgraph_median_ms']:.0f}" for r in rounds)
              + " ms (VTK / volgraph); images differ per channel (R/G/B, of 255) by mean "
              + "/".join(f"{x:g}" for x in diff["mean_abs"]) + ", max " + "/".join(str(x) for x in diff["max_abs"]) + ".")
    say(f"README line:\n{readme}")

    results = {
        "date": date, "cpu": cpu, "cpus": ncpu, "vtk_version": vtk_scene.version,
        "vtk_window": vtk_scene.window_class, "vtk_gl": vtk_scene.gl, "backend": args.backend,
        "volgraph": volgraph, "volgraph_device": device, "size": args.size, "frames": args.frames,
        "warmup": args.warmup, "vtk_first_frame_ms": vtk_scene.first_frame_ms, "rounds": rounds, "vtk_median_ms": vtk_med, "vtk_median_all_frames_ms": vtk_all,
        "volgraph_median_ms": vg_med, "ratio_vtk_over_volgraph": ratio, "image_diff": diff,
        "graph": str(graph), "readme_line": readme,
    }
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    say(f"results:          {out / 'results.json'}")


if __name__ == "__main__":
    main()

"""In-memory volumes render like the same data saved as NIfTI (and read by volgraph's own loader)."""

from __future__ import annotations

from pathlib import Path

import nibabel as nib
import numpy as np
import pytest

import volgraph
from conftest import cli_render, max_diff

# Anisotropic voxels, x flipped, a translation: the affine must be used as it is.
AFFINE = np.array(
    [
        [-0.75, 0.0, 0.0, 9.0],
        [0.0, 1.25, 0.0, -12.5],
        [0.0, 0.0, 2.5, -20.0],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
SHAPE = (24, 20, 16)  # i, j, k: all different, so a transposed array cannot pass for the right one

GRAPH = """
[scene]
size = [40, 32]
background = [0.0, 0.0, 0.0, 1.0]
step = 0.5
step_unit = "voxel"

[camera]
projection = "perspective"
eye = [45.0, -52.0, 30.0]
target = [0.5, -0.5, -1.0]
up = [0.0, 0.0, 1.0]
fov_y = 30.0

[[node]]
id = 1
kind = "volume"
label = "scan"
params = {{ file = "{file}" }}

[[node]]
id = 2
kind = "classify.lut1d"
inputs = {{ in = 1 }}
params = {{ tf = "hot", window_center = {center}, window_width = {width}, opacity = 0.6 }}

[[node]]
id = 3
kind = "shade.phong"
inputs = {{ in = 2 }}

[[node]]
id = 4
kind = "combine.linear"
inputs = {{ in = [3] }}

[[node]]
id = 5
kind = "composite.front_to_back"
inputs = {{ in = 4 }}
"""


def phantom(dtype: type = np.float32, seed: int = 0) -> np.ndarray:
    """A lopsided sphere, a block in one corner and a bar: nothing symmetric."""
    i, j, k = np.meshgrid(*(np.arange(n) for n in SHAPE), indexing="ij")
    rng = np.random.default_rng(seed)
    centre = np.array([9.0, 11.0, 7.0]) + rng.uniform(-1, 1, 3)
    r = np.sqrt(((i - centre[0]) * 1.0) ** 2 + ((j - centre[1]) * 1.3) ** 2 + ((k - centre[2]) * 2.0) ** 2)
    v = np.clip(800.0 - 100.0 * r, 0.0, None)
    v[18:23, 1:6, 10:15] = 900.0
    v[2:20, 15:17, 2:4] = 500.0
    return v.astype(dtype)


def write_graph(folder: Path, file: str, center: float = 500.0, width: float = 800.0, name: str = "g.toml") -> Path:
    path = folder / name
    path.write_text(GRAPH.format(file=file, center=center, width=width))
    return path


def save_nifti(folder: Path, data: np.ndarray, name: str = "scan.nii", slope: float | None = None, inter: float = 0.0) -> Path:
    img = nib.Nifti1Image(data, AFFINE)
    if slope is not None:
        img.header.set_slope_inter(slope, inter)
    path = folder / name
    nib.save(img, path)
    return path


@pytest.fixture
def scan(tmp_path: Path) -> tuple[np.ndarray, Path, np.ndarray]:
    """The phantom, its NIfTI file's graph, and the file's image rendered by the CLI."""
    data = phantom()
    save_nifti(tmp_path, data)
    graph = write_graph(tmp_path, "scan.nii")
    cli = cli_render(graph, tmp_path / "cli.png")
    assert cli[..., :3].max() > 50, "the phantom must be visible"
    return data, graph, cli


def test_array_renders_like_the_nifti_file(tmp_path: Path, scan: tuple[np.ndarray, Path, np.ndarray]) -> None:
    data, graph, cli = scan
    from_file = volgraph.render(graph)
    assert max_diff(from_file, cli) <= 1
    absent = write_graph(tmp_path, "no/such/scan.nii", name="absent.toml")
    assert not (tmp_path / "no/such/scan.nii").exists()
    from_array = volgraph.render(absent, volumes={1: (data, AFFINE)})
    diff = max_diff(from_array, from_file)
    print(f"array vs NIfTI file: max difference {diff}/255")
    assert diff <= 1
    by_label = volgraph.render(absent, volumes={"scan": (data, AFFINE)})
    assert max_diff(by_label, from_file) <= 1


def test_memory_order_does_not_matter_but_axes_do(tmp_path: Path, scan: tuple[np.ndarray, Path, np.ndarray]) -> None:
    data, _, cli = scan
    absent = write_graph(tmp_path, "absent.nii", name="absent.toml")
    c_order = volgraph.render(absent, volumes={1: (np.ascontiguousarray(data), AFFINE)})
    f_order = volgraph.render(absent, volumes={1: (np.asfortranarray(data), AFFINE)})
    strided = volgraph.render(absent, volumes={1: (np.pad(data, 1)[1:-1, 1:-1, 1:-1], AFFINE)})
    for name, img in [("C", c_order), ("F", f_order), ("strided", strided)]:
        diff = max_diff(img, cli)
        print(f"{name}-ordered array vs the CLI's NIfTI render: max difference {diff}/255")
        assert diff <= 1, name
    # Wrong arrays give other images: axes reversed (i taken as k), and i flipped.
    transposed = volgraph.render(absent, volumes={1: (np.ascontiguousarray(data.transpose(2, 1, 0)), AFFINE)})
    flipped = volgraph.render(absent, volumes={1: (np.ascontiguousarray(data[::-1]), AFFINE)})
    for name, img in [("transposed", transposed), ("flipped", flipped)]:
        diff = max_diff(img, cli)
        print(f"{name} array: max difference {diff}/255")
        assert diff > 20, name


@pytest.mark.parametrize("dtype", [np.uint8, np.int8, np.uint16, np.int16, np.uint32, np.int32, np.float32, np.float64])
def test_every_supported_dtype_matches_its_nifti(tmp_path: Path, dtype: type) -> None:
    data = (phantom() / 8.0).astype(dtype)  # 0..112 fits every type
    save_nifti(tmp_path, data)
    graph = write_graph(tmp_path, "scan.nii", center=60.0, width=100.0)
    from_file = cli_render(graph, tmp_path / "cli.png")
    absent = write_graph(tmp_path, "absent.nii", center=60.0, width=100.0, name="absent.toml")
    got = volgraph.render(absent, volumes={1: (data, AFFINE)})
    assert max_diff(got, from_file) <= 1, np.dtype(dtype).name


def test_nibabel_image_with_scaling_reads_like_the_file(tmp_path: Path) -> None:
    # int16 stored values with slope 2, intercept -100: the loader scales them.
    stored = (phantom() / 2.0).astype(np.int16)
    path = save_nifti(tmp_path, stored, slope=2.0, inter=-100.0)
    graph = write_graph(tmp_path, "scan.nii", center=400.0, width=900.0)
    cli = cli_render(graph, tmp_path / "cli.png")
    absent = write_graph(tmp_path, "absent.nii", center=400.0, width=900.0, name="absent.toml")
    img = nib.load(path)
    as_image = volgraph.render(absent, volumes={1: img})
    scaled = volgraph.render(absent, volumes={1: (img.get_fdata(), img.affine)})
    unscaled = volgraph.render(absent, volumes={1: (stored, AFFINE)})
    assert max_diff(as_image, cli) <= 1
    assert max_diff(scaled, cli) <= 1
    assert max_diff(unscaled, cli) > 20, "without the scaling the values are others"


def test_each_array_is_its_own_volume(tmp_path: Path) -> None:
    # Two patients under the same node path: the second must not reuse the
    # first one's texture, and the file under that path is read again after.
    first, second = phantom(seed=1), phantom(seed=2)
    second[2:8, 2:8, 2:8] = 950.0
    save_nifti(tmp_path, first, "first.nii")
    save_nifti(tmp_path, second, "second.nii")
    save_nifti(tmp_path, second, "shared.nii")
    cli_first = cli_render(write_graph(tmp_path, "first.nii", name="first.toml"), tmp_path / "first.png")
    cli_second = cli_render(write_graph(tmp_path, "second.nii", name="second.toml"), tmp_path / "second.png")
    assert max_diff(cli_first, cli_second) > 20
    shared = write_graph(tmp_path, "shared.nii", name="shared.toml")
    assert max_diff(volgraph.render(shared, volumes={1: (first, AFFINE)}), cli_first) <= 1
    assert max_diff(volgraph.render(shared, volumes={1: (second, AFFINE)}), cli_second) <= 1
    assert max_diff(volgraph.render(shared, volumes={1: (first, AFFINE)}), cli_first) <= 1
    # No array now: the file at that path (the second phantom) is what is drawn.
    assert max_diff(volgraph.render(shared), cli_second) <= 1
    volgraph.clear_cache()
    assert max_diff(volgraph.render(shared), cli_second) <= 1


def test_bad_volumes_raise_value_error_naming_the_key(tmp_path: Path) -> None:
    graph = write_graph(tmp_path, "absent.nii")
    data = phantom()
    cases = [
        ({99: (data, AFFINE)}, r"volumes\[99\]: the graph has no node 99"),
        ({2: (data, AFFINE)}, r"volumes\[2\]: node 2 is a `classify.lut1d` node"),
        ({"nope": (data, AFFINE)}, r"volumes\['nope'\]: no volume node has the label"),
        ({1: (data[0], AFFINE)}, r"volumes\[1\]: the array has 2 dimension"),
        ({1: (data[..., None], AFFINE)}, r"volumes\[1\]: the array has 4 dimension"),
        ({1: (data, AFFINE[:3])}, r"volumes\[1\]: the affine must be a 4×4 array"),
        ({1: (data, np.zeros((4, 4)))}, r"volumes\[1\]: the affine's last row"),
        ({1: (data, np.diag([1.0, 1.0, 0.0, 1.0]))}, r"volumes\[1\]: the affine is singular"),
        ({1: (data.astype(np.int64), AFFINE)}, r"volumes\[1\]: unsupported dtype int64"),
        ({1: (data > 0, AFFINE)}, r"volumes\['?1'?\]: unsupported dtype bool"),
        ({1: data}, r"volumes\[1\]: expected \(array, affine\)"),
    ]
    for volumes, pattern in cases:
        with pytest.raises(ValueError, match=pattern):
            volgraph.render(graph, volumes=volumes)
    with pytest.raises(ValueError, match="given more than once"):
        volgraph.render(graph, volumes={1: (data, AFFINE), "scan": (data, AFFINE)})


def test_missing_file_without_an_array_is_a_graph_error(tmp_path: Path) -> None:
    graph = write_graph(tmp_path, "absent.nii")
    with pytest.raises(volgraph.GraphError) as e:
        volgraph.render(graph)
    (d,) = e.value.diagnostics
    assert (d.code, d.node) == ("E015", 1)


def test_big_endian_arrays_are_read_by_value(tmp_path: Path, scan: tuple[np.ndarray, Path, np.ndarray]) -> None:
    data, _, cli = scan
    absent = write_graph(tmp_path, "absent.nii", name="absent.toml")
    swapped = data.astype(data.dtype.newbyteorder(">"))
    assert max_diff(volgraph.render(absent, volumes={1: (swapped, AFFINE)}), cli) <= 1

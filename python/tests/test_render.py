"""volgraph.render gives the CLI's PNG, byte for byte (allowed: 1/255 per channel)."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import volgraph
from conftest import cli_render, max_diff, run_cli

DEMO = "graphs/demo.toml"


def test_demo_equals_cli_png(tmp_path: Path) -> None:
    expected = cli_render(DEMO, tmp_path / "cli.png", size=(64, 64))
    got = volgraph.render(volgraph.load_graph(DEMO), size=(64, 64))
    assert got.shape == (64, 64, 4) and got.dtype == np.uint8
    diff = max_diff(got, expected)
    print(f"demo 64x64: max difference to the CLI's PNG {diff}/255")
    assert diff <= 1
    # Not a blank image that would equal anything blank.
    assert got[..., :3].max() > 50 and len(np.unique(got.reshape(-1, 4), axis=0)) > 100


def test_sets_equal_cli_sets(tmp_path: Path) -> None:
    sets = ["2.opacity=0.3", "camera.eye=[0,-500,0]", "scene.step=0.25"]
    expected = cli_render(DEMO, tmp_path / "cli.png", size=(48, 40), sets=sets)
    plain = volgraph.render(DEMO, size=(48, 40))
    assert max_diff(plain, expected) > 10, "the assignments must change the image"
    as_list = volgraph.render(DEMO, size=(48, 40), set=sets)
    as_dict = volgraph.render(DEMO, size=(48, 40), set={"2.opacity": 0.3, "camera.eye": [0, -500, 0], "scene.step": 0.25})
    g = volgraph.load_graph(DEMO)
    g.set("2.opacity=0.3")
    g.set("camera.eye", np.array([0.0, -500.0, 0.0]))
    g.set("scene.step", np.float32(0.25))
    on_graph = volgraph.render(g, size=(48, 40))
    for name, got in [("list", as_list), ("dict", as_dict), ("Graph.set", on_graph)]:
        assert got.shape == (40, 48, 4)
        diff = max_diff(got, expected)
        print(f"set= as {name}: max difference {diff}/255")
        assert diff <= 1, name


def test_render_does_not_edit_the_graph() -> None:
    g = volgraph.load_graph(DEMO)
    before = g.to_toml()
    volgraph.render(g, size=(8, 8), set={"2.opacity": 0.5})
    assert g.to_toml() == before


def test_graph_nodes_and_toml(tmp_path: Path) -> None:
    g = volgraph.load_graph(DEMO)
    assert g.path == DEMO
    assert g.size == (512, 512)
    nodes = {n["id"]: n for n in g.nodes}
    assert sorted(nodes) == [1, 2, 3, 4, 5, 6, 7, 8]
    assert nodes[1] == {
        "id": 1,
        "kind": "volume",
        "label": "MNI T1",
        "params": {"file": "../data/mni_icbm152_t1.nii.gz", "modality": "mr-t1"},
        "inputs": {},
    }
    assert nodes[7]["inputs"] == {"in": [3, 6]}
    assert nodes[2]["params"]["opacity"] == 0.1 and nodes[3]["label"] is None
    g.set("2.opacity", 0.25)
    g.set("camera.eye=[0, -500, 0]")
    text = g.to_toml()
    assert "opacity = 0.25" in text and "eye = [0.0, -500.0, 0.0]" in text
    # The text is a graph file: loaded back it is the same graph.
    again = tmp_path / "again.toml"
    again.write_text(text)
    assert volgraph.load_graph(again).to_toml() == text


def test_bad_assignments_raise_value_error() -> None:
    g = volgraph.load_graph(DEMO)
    with pytest.raises(ValueError, match="there is no node 42"):
        g.set("42.opacity=1")
    with pytest.raises(ValueError, match="expected NODE.PARAM=VALUE"):
        g.set("opacity")
    with pytest.raises(ValueError, match="there is no node 42"):
        volgraph.render(g, size=(8, 8), set=["42.opacity=1"])
    with pytest.raises(ValueError, match="between 1 and 16384"):
        volgraph.render(g, size=(0, 8))
    with pytest.raises(TypeError):
        g.set("2.opacity", object())


def test_graph_pickles_with_its_edits() -> None:
    g = volgraph.load_graph(DEMO)
    g.set("2.opacity", 0.3)
    back = pickle.loads(pickle.dumps(g))
    assert back.to_toml() == g.to_toml() and back.path == g.path
    assert back.nodes == g.nodes
    copied = g.copy()
    copied.set("2.opacity", 0.9)
    assert g.nodes[1]["params"]["opacity"] == 0.3


def demo_elsewhere(folder: Path, old: str = "", new: str = "") -> Path:
    """graphs/demo.toml written in `folder`, its data named by absolute paths, `old` replaced by `new`."""
    text = Path(DEMO).read_text()
    if old:
        assert old in text
        text = text.replace(old, new)
    graph = folder / "demo.toml"
    graph.write_text(text.replace('"../data/', f'"{Path("data").resolve()}/'))
    return graph


def test_graph_path_argument_and_the_graphs_own_size(tmp_path: Path) -> None:
    graph = demo_elsewhere(tmp_path, "size = [512, 512]", "size = [24, 16]")
    got = volgraph.render(str(graph))
    assert got.shape == (16, 24, 4)
    assert max_diff(got, cli_render(graph, tmp_path / "cli.png")) <= 1


def test_volume_error_names_the_file_as_the_cli_does(tmp_path: Path) -> None:
    bad = tmp_path / "garbage.nii"
    bad.write_bytes(b"this is not a NIfTI file at all" * 20)
    graph = demo_elsewhere(tmp_path, "../data/mni_icbm152_t1.nii.gz", str(bad))
    with pytest.raises(volgraph.VolumeError) as e:
        volgraph.render(graph, size=(8, 8))
    assert str(e.value).startswith(str(bad)) and e.value.path == str(bad)
    p = run_cli("render", str(graph), "-o", str(tmp_path / "x.png"), "--size", "8x8")
    assert p.returncode != 0
    assert str(e.value) in p.stderr


def test_gpu_error_without_an_adapter_says_what_to_install(tmp_path: Path) -> None:
    # No Vulkan driver: the same message as the CLI's, with its install hint.
    env = dict(os.environ, VK_ICD_FILENAMES=str(tmp_path / "none.json"), VK_DRIVER_FILES=str(tmp_path / "none.json"))
    code = (
        "import volgraph\n"
        "try:\n"
        "    volgraph.render('graphs/demo.toml', size=(8, 8))\n"
        "except volgraph.GpuError as e:\n"
        "    print(e)\n"
        "else:\n"
        "    print('rendered')\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr
    message = p.stdout.strip()
    if message == "rendered":
        pytest.skip("an adapter other than Vulkan's is present")
    assert "apt-get install -y mesa-vulkan-drivers libvulkan1" in message
    cli = run_cli("render", DEMO, "-o", str(tmp_path / "x.png"), "--size", "8x8", env=env)
    assert cli.returncode != 0 and message in cli.stderr


def test_a_lost_device_is_a_gpu_error_and_the_next_render_opens_a_new_one(tmp_path: Path) -> None:
    # VOLGRAPH_FAULT=device-lost destroys the first device before its first
    # frame (the renderer's fault hook); a device opened after that is whole.
    env = dict(os.environ, VOLGRAPH_FAULT="device-lost")
    code = (
        "import volgraph\n"
        "try:\n"
        "    volgraph.render('graphs/demo.toml', size=(16, 16))\n"
        "except volgraph.GpuError as e:\n"
        "    print('lost:', e)\n"
        "else:\n"
        "    print('rendered the first time')\n"
        "import os\n"
        "del os.environ['VOLGRAPH_FAULT']\n"
        "img = volgraph.render('graphs/demo.toml', size=(16, 16))\n"
        "print('second:', img.shape, int(img.max()))\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    assert lines[0].startswith("lost: the GPU device was lost"), p.stdout
    assert lines[1].startswith("second: (16, 16, 4)") and int(lines[1].split()[-1]) > 0, p.stdout


def test_a_small_gpu_memory_budget_draws_coarser_and_warns(tmp_path: Path) -> None:
    """As ``--gpu-memory``: the demo's volumes drawn coarser, each named in a
    CoarserLevelWarning, the picture the CLI's on the same budget; room for
    nothing at all raises GpuError; a bad size is a ValueError."""
    expected = cli_render(DEMO, tmp_path / "cli.png", size=(48, 48), sets=[], budget="4M")
    with pytest.warns(volgraph.CoarserLevelWarning, match="is drawn at a coarser level") as caught:
        got = volgraph.render(DEMO, size=(48, 48), gpu_memory="4M")
    assert all("--gpu-memory" in str(w.message) for w in caught)
    assert max_diff(got, expected) <= 1
    full = volgraph.render(DEMO, size=(48, 48), gpu_memory=1 << 30)
    assert max_diff(full, got) > 2, "the coarse levels drew the full picture"
    with pytest.raises(volgraph.GpuError, match="over the budget"):
        volgraph.render(DEMO, size=(48, 48), gpu_memory=2048)
    with pytest.raises(ValueError, match="gpu_memory"):
        volgraph.render(DEMO, size=(48, 48), gpu_memory="lots")

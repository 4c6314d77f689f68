//! What a user sees when things fail underneath: the GPU running out of
//! memory during an upload or a frame, the device being lost, and a case
//! save killed part way. GPU faults are forced through the renderer's
//! fault hook (`volgraph::render::Fault`, or `VOLGRAPH_FAULT` for a whole
//! process); a forced device loss is real (`wgpu::Device::destroy`).

use crate::common::{self, blob_and_tube, graph_in, max_diff, registry};
use std::process::Command;
use volgraph::graph::file as graph_file;
use volgraph::render::{Fault, RenderError, Renderer};

fn blob_case(dir: &std::path::Path) -> volgraph::graph::SceneGraph {
    blob_and_tube(dir);
    graph_in(dir, "blob.toml", &common::blob_case_text())
}

#[test]
fn out_of_memory_names_what_failed_and_the_renderer_carries_on() {
    let Some(mut r) = common::renderer() else { return };
    let dir = tempfile::tempdir().unwrap();
    let g = blob_case(dir.path());
    let reg = registry();

    // During the upload: the error names the volume's file and its bytes.
    r.gpu.inject(Fault::OutOfMemoryOnUpload);
    let e = r.prepare(&g, &reg).err().expect("an upload that ran out of memory succeeded");
    let RenderError::OutOfMemory { what, bytes } = &e else { panic!("not an out-of-memory error: {e}") };
    assert!(what.contains("blob.nii"), "{e}");
    assert_eq!(*bytes, 32 * 32 * 32 * 4, "blob.nii is 32³ float voxels: {e}");
    assert!(e.to_string().contains("ran out of memory") && e.to_string().contains("--gpu-memory"), "{e}");

    // The same renderer then prepares and draws the case as a fresh one does.
    let p = r.prepare(&g, &reg).unwrap_or_else(|e| panic!("after the fault: {e}"));
    let after = r.render_image(&p, &g, g.scene.size).unwrap();
    let mut fresh = common::renderer().unwrap();
    let pf = fresh.prepare(&g, &reg).unwrap();
    let expected = fresh.render_image(&pf, &g, g.scene.size).unwrap();
    assert_eq!(max_diff(&after, &expected), 0);
    assert!(after.pixels().any(|p| p.0[0] > 50), "the blob is not in the image");

    // During a frame: the error names the render target; the next frame draws.
    r.gpu.inject(Fault::OutOfMemoryOnRender);
    let e = r.render_image(&p, &g, [40, 30]).expect_err("a frame that ran out of memory succeeded");
    assert!(matches!(&e, RenderError::OutOfMemory { what, .. } if what.contains("40×30 render target")), "{e}");
    assert_eq!(max_diff(&r.render_image(&p, &g, g.scene.size).unwrap(), &expected), 0);
}

#[test]
fn a_lost_device_is_reported_and_a_new_renderer_draws_again() {
    let Some(mut r) = common::renderer() else { return };
    let dir = tempfile::tempdir().unwrap();
    let g = blob_case(dir.path());
    let reg = registry();
    let p = r.prepare(&g, &reg).unwrap();
    let before = r.render_image(&p, &g, g.scene.size).unwrap();

    r.gpu.inject(Fault::LoseDevice);
    let e = r.render_image(&p, &g, g.scene.size).expect_err("a frame on a destroyed device succeeded");
    assert!(matches!(e, RenderError::DeviceLost(_)), "{e}");
    assert!(r.gpu.lost().is_some(), "wgpu did not report the device lost");
    // Every later call says the same, promptly, instead of hanging or panicking.
    for _ in 0..3 {
        assert!(matches!(r.render_image(&p, &g, g.scene.size), Err(RenderError::DeviceLost(_))));
        assert!(matches!(r.prepare(&g, &reg), Err(RenderError::DeviceLost(_))));
    }
    let mut again = Renderer::new().unwrap();
    let p2 = again.prepare(&g, &reg).unwrap();
    assert_eq!(max_diff(&again.render_image(&p2, &g, g.scene.size).unwrap(), &before), 0);
}

#[test]
fn render_exits_1_on_a_gpu_fault_and_leaves_an_old_image_alone() {
    if std::env::var_os("VOLGRAPH_SKIP_GPU").is_some() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let g = blob_case(dir.path());
    let out = dir.path().join("out.png");
    std::fs::write(&out, b"the previous image").unwrap();
    for (fault, says) in [
        ("oom-upload", "ran out of memory allocating volume"),
        ("oom-render", "ran out of memory allocating the 48×48 render target"),
        ("device-lost", "the GPU device was lost"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_volgraph"))
            .args(["render", g.path.to_str().unwrap(), "-o", out.to_str().unwrap()])
            .env(volgraph::render::FAULT_ENV, fault)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{fault}: {stderr}");
        assert!(stderr.contains(says), "{fault}: {stderr}");
        assert!(!stderr.contains("panicked"), "{fault}: {stderr}");
        assert_eq!(std::fs::read(&out).unwrap(), b"the previous image", "{fault} touched the old image");
    }
    // Without a fault the same command renders.
    let o = Command::new(env!("CARGO_BIN_EXE_volgraph"))
        .args(["render", g.path.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    image::open(&out).unwrap();
}

/// The environment variable that turns [`save_loop_child`] into a saver.
const SAVE_LOOP: &str = "VOLGRAPH_TEST_SAVE_LOOP";

/// Two cases of different sizes: a small one and one of many nodes.
fn two_cases() -> (String, String) {
    let small = std::fs::read_to_string(common::root().join("graphs/demo.toml")).unwrap();
    let mut big = String::from(&small);
    for i in 0..400 {
        big.push_str(&format!(
            "\n[[node]]\nid = {}\nkind = \"classify.lut1d\"\ninputs = {{ in = 1 }}\nlabel = \"copy {i} of a table, to make the file long\"\nparams = {{ tf = \"hot\", window_center = {i}.5 }}\n",
            1000 + i
        ));
    }
    let path = std::path::Path::new("case.toml");
    let a = graph_file::to_string(&graph_file::parse(path, &small).unwrap());
    let b = graph_file::to_string(&graph_file::parse(path, &big).unwrap());
    (a, b)
}

/// Not a test of its own: with [`SAVE_LOOP`] set (by the kill test, in a
/// child process) it saves the two cases over one file, alternately, until
/// it is killed.
#[test]
#[ignore = "a helper: a_save_killed_at_any_point_leaves_the_old_or_the_new_case runs it in a child process"]
fn save_loop_child() {
    let Some(path) = std::env::var_os(SAVE_LOOP) else { return };
    let path = std::path::PathBuf::from(path);
    let (a, b) = two_cases();
    let ga = graph_file::parse(&path, &a).unwrap();
    let gb = graph_file::parse(&path, &b).unwrap();
    loop {
        graph_file::save(&gb, &path).unwrap();
        graph_file::save(&ga, &path).unwrap();
    }
}

#[test]
fn a_save_killed_at_any_point_leaves_the_old_or_the_new_case() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("case.toml");
    let (a, b) = two_cases();
    assert!(b.len() > 20 * a.len() / 2, "the cases must differ in size: {} and {} bytes", a.len(), b.len());
    std::fs::write(&path, &a).unwrap();
    let rounds = 120;
    let (mut saw_a, mut saw_b, mut temps) = (0, 0, 0);
    // Kill points spread over the child's start-up and its save loop.
    let mut seed = 0x9e3779b97f4a7c15u64;
    for round in 0..rounds {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "faults::save_loop_child", "--ignored", "--nocapture", "--test-threads=1"])
            .env(SAVE_LOOP, &path)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_micros(20_000 + seed % 60_000));
        child.kill().unwrap();
        child.wait().unwrap();
        let left = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("round {round}: the case file is gone: {e}"));
        if left == a {
            saw_a += 1;
        } else if left == b {
            saw_b += 1;
        } else {
            panic!("round {round}: the case file is neither case ({} bytes): a save was torn", left.len());
        }
        graph_file::parse(&path, &left).unwrap_or_else(|d| panic!("round {round}: {}", d.render(&[])));
        // A killed save may leave its temporary file; the next save removes
        // it, so they never pile up.
        let left_over = std::fs::read_dir(dir.path()).unwrap().filter(|e| e.as_ref().unwrap().path() != path).count();
        assert!(left_over <= 2, "round {round}: {left_over} temporary files left by killed saves pile up");
        temps = temps.max(left_over);
    }
    eprintln!("kill test: {rounds} rounds, old case left {saw_a} times, new case {saw_b} times, at most {temps} temporary file(s) at once");
    assert!(saw_b > 0 && saw_a > 0, "the kills never landed between two saves (a {saw_a}, b {saw_b}): the test proves nothing");
}

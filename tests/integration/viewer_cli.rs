//! `volgraph view` as a real program: the window under Xvfb with
//! `--screenshot`, and bad input reported without a window.

use crate::common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn view_args_are_consistent() {
    use clap::CommandFactory;
    volgraph::cli::Cli::command().debug_assert();
}

#[test]
fn view_reports_bad_input_without_a_window() {
    let exe = env!("CARGO_BIN_EXE_volgraph");
    let out = Command::new(exe).args(["view", "no/such/case.toml"]).env_remove("DISPLAY").env_remove("WAYLAND_DISPLAY").output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("no/such/case.toml") && err.contains("no such file"), "{err}");

    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.toml");
    std::fs::write(&bad, "[[node]]\nid = 1\nkind = \"volume\"\nparams = { file = 3 }\n[[node]\n").unwrap();
    let out = Command::new(exe).arg("view").arg(&bad).env_remove("DISPLAY").env_remove("WAYLAND_DISPLAY").output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("broken.toml"), "the error names the file: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

struct Xvfb(Child, u32);

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `Xvfb :N` on a free display number, or says why not.
fn xvfb() -> Result<Xvfb, String> {
    let n = (90..200)
        .find(|n| !Path::new(&format!("/tmp/.X{n}-lock")).exists() && !Path::new(&format!("/tmp/.X11-unix/X{n}")).exists())
        .ok_or("no free X display number")?;
    let child = Command::new("Xvfb")
        .args([format!(":{n}"), "-screen".into(), "0".into(), "1024x768x24".into(), "-nolisten".into(), "tcp".into()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot start Xvfb ({e}); install it with apt-get install -y xvfb"))?;
    let mut x = Xvfb(child, n);
    let start = Instant::now();
    while !Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() {
        if let Ok(Some(status)) = x.0.try_wait() {
            return Err(format!("Xvfb :{n} exited at start ({status})"));
        }
        if start.elapsed() > Duration::from_secs(10) {
            return Err(format!("Xvfb :{n} did not come up within 10 s"));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(x)
}

fn rect(stderr: &str, name: &str) -> [u32; 4] {
    let line =
        stderr.lines().find(|l| l.starts_with(&format!("layout {name} "))).unwrap_or_else(|| panic!("no layout line for {name}: {stderr}"));
    let v: Vec<u32> = line.split_whitespace().skip(2).map(|x| x.parse::<i64>().unwrap().max(0) as u32).collect();
    [v[0], v[1], v[2], v[3]]
}

fn region(img: &image::RgbaImage, r: [u32; 4]) -> image::RgbaImage {
    image::imageops::crop_imm(img, r[0], r[1], r[2], r[3]).to_image()
}

#[test]
fn view_screenshot_under_xvfb() {
    if std::env::var_os("VOLGRAPH_SKIP_GPU").is_some() {
        eprintln!("skipping: VOLGRAPH_SKIP_GPU is set");
        return;
    }
    let x = match xvfb() {
        Ok(x) => x,
        Err(e) => {
            common::cannot_run(format!("the window test needs Xvfb: {e}"));
            return;
        }
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("shot.png");
    let mut child = Command::new(env!("CARGO_BIN_EXE_volgraph"))
        .arg("view")
        .arg(common::root().join("graphs/demo.toml"))
        .arg("--screenshot")
        .arg(&out)
        .args(["--frames", "3", "--window-size", "800x600", "--max-res", "128"])
        .env("DISPLAY", format!(":{}", x.1))
        .env_remove("WAYLAND_DISPLAY")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(180) {
            let _ = child.kill();
            panic!("volgraph view did not exit within 180 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "volgraph view failed: {err}");
    let img = image::open(&out).unwrap_or_else(|e| panic!("{}: {e}\n{err}", out.display())).to_rgba8();
    common::keep(&img, "viewer_window.png");
    assert_eq!(img.dimensions(), (800, 600), "the window's size (pixels per point 1 under Xvfb)");
    // The 3D view: many distinct colours that are not the background.
    let v3 = region(&img, rect(&err, "3d"));
    let bg = v3.get_pixel(1, 1).0;
    let colours: std::collections::BTreeSet<[u8; 4]> = v3.pixels().map(|p| p.0).filter(|p| *p != bg).collect();
    assert!(colours.len() > 500, "3D view shows the volume ({} colours)", colours.len());
    // Each slice view: anatomy (a good share of bright, varied pixels).
    for name in ["axial", "coronal", "sagittal"] {
        let s = region(&img, rect(&err, name));
        let lit = s.pixels().filter(|p| p.0[..3].iter().map(|c| *c as u32).sum::<u32>() > 120).count();
        let total = (s.width() * s.height()) as usize;
        assert!(lit * 10 > total, "{name} view shows anatomy ({lit} of {total} pixels lit)");
    }
}

//! Writes the clinical-size volumes the README's memory and level figures
//! are measured on (run from the repository root: `cargo run --release
//! --example clinical_size`), under `target/clinical/` (over 1 GB in all,
//! so not committed), each with a graph:
//!
//! - `ct_head.nii`: a 512×512×600 int16 head CTA stand-in in Hounsfield
//!   units (0.45 × 0.45 × 0.35 mm): air −1000, soft tissue 40, a skull
//!   shell 1000–1600, brain 35, contrast-filled arteries 350. 315 MB, as a
//!   routine CTA. `ct_head.toml` draws it with the CT bone-and-vessel window.
//! - `one_gb.nii`: a 640³ float32 volume of the same head (1.05 GB).
//!   `one_gb.toml` draws it alike; on `--gpu-memory 256M` it is drawn a
//!   level coarser.
//!
//! Deterministic: the same files every run.
use glam::DVec3;
use std::path::Path;
use volgraph::phantom::{Phantom, segment_distance};

/// The head in HU at world point `w` (mm, centred).
fn head_hu(w: DVec3) -> f32 {
    let r = ((w.x / 80.0).powi(2) + (w.y / 95.0).powi(2) + (w.z / 85.0).powi(2)).sqrt();
    let arteries = [
        (DVec3::new(18.0, 0.0, -70.0), DVec3::new(15.0, 5.0, -10.0)),
        (DVec3::new(-18.0, 0.0, -70.0), DVec3::new(-15.0, 5.0, -10.0)),
        (DVec3::new(15.0, 5.0, -10.0), DVec3::new(55.0, -10.0, 30.0)),
        (DVec3::new(-15.0, 5.0, -10.0), DVec3::new(-55.0, -10.0, 30.0)),
        (DVec3::new(0.0, 30.0, -5.0), DVec3::new(0.0, 60.0, 50.0)),
    ];
    if arteries.iter().any(|(a, b)| segment_distance(w, *a, *b) < 2.0) && r < 0.9 {
        return 350.0;
    }
    if r < 0.88 {
        35.0 + 5.0 * (w.x * 0.2).sin() as f32
    } else if r < 0.95 {
        1000.0 + 600.0 * ((r - 0.88) / 0.07 * std::f64::consts::PI).sin() as f32
    } else if r < 1.0 {
        40.0
    } else {
        -1000.0
    }
}

fn graph(file: &str) -> String {
    format!(
        "[scene]\nsize = [256, 256]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 0.5\nstep_unit = \"voxel\"\n\n\
         [camera]\nprojection = \"perspective\"\neye = [0.0, -520.0, 120.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 1.0]\nfov_y = 30.0\n\n\
         [[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"{file}\" }}\n\n\
         [[node]]\nid = 2\nkind = \"classify.lut1d\"\ninputs = {{ in = 1 }}\n[node.params]\ntf = \"ct_bone\"\nwindow_center = 600.0\nwindow_width = 1400.0\n\n\
         [[node]]\nid = 3\nkind = \"shade.phong\"\ninputs = {{ in = 2 }}\n\n\
         [[node]]\nid = 4\nkind = \"combine.linear\"\ninputs = {{ in = [3] }}\n\n\
         [[node]]\nid = 5\nkind = \"composite.front_to_back\"\ninputs = {{ in = 4 }}\n"
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = Path::new("target/clinical");
    std::fs::create_dir_all(out)?;
    let mut ct = Phantom::centred([512, 512, 600], [0.45, 0.45, 0.35]);
    ct.fill(|w, _| head_hu(w));
    ct.write_nifti_i16(&out.join("ct_head.nii"))?;
    std::fs::write(out.join("ct_head.toml"), graph("ct_head.nii"))?;
    drop(ct);
    let mut big = Phantom::centred([640, 640, 640], [0.36, 0.36, 0.33]);
    big.fill(|w, _| head_hu(w));
    big.write_nifti(&out.join("one_gb.nii"))?;
    std::fs::write(out.join("one_gb.toml"), graph("one_gb.nii"))?;
    println!("wrote {}", out.display());
    Ok(())
}

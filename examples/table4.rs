//! Beyer et al. 2007, Table 4 on volgraph: the frame time of each
//! visualization method on one head, as ratios to multi-volume blending.
//!
//! `cargo run --release --example table4 [-- SIZE ROUNDS]` (default 192, 2)
//! builds the synthetic head (the committed `data/phantoms/head_*`
//! phantoms: CT in HU, MR, vessels, 96³ at 2 mm) plus an object-ID map
//! derived from it (1 scalp, 2 bone, 3 brain, 4 vessels) in a temporary
//! folder, and times, alternating round by round on the same renderer:
//!
//! - blending: CT (bone), MR and vessels, each with its own table, Phong, front to back (3 volumes);
//! - skull peeling: MR and vessels accumulated, the CT deciding bone (3 volumes);
//! - segmented: the object map picks per object CT (bone, shaded, clipped
//!   to open the skull), MR (brain, shaded) or the vessels (MIP) — scalp hidden (4 volumes);
//! - smooth segmented: the same with `classify.smooth_boundaries` (2 steps of 1 mm).
//!
//! It prints the median frame times and their ratios to blending; the
//! README quotes them beside Table 4's.

use std::path::Path;
use volgraph::bench::{BenchSpec, measure};
use volgraph::graph::file as graph_file;
use volgraph::phantom::{HeadFeatures, Phantom, head};
use volgraph::registry::Registry;

const HEADER: &str = "[scene]\nsize = [SIZE, SIZE]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 0.5\nstep_unit = \"voxel\"\nopacity_unit = 2.0\n\
[camera]\nprojection = \"perspective\"\neye = [160.0, -260.0, 200.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 1.0]\nfov_y = 30.0\n";

const MR_TF: &str = "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.47, 0.0, 0.0, 0.0, 0.0], [0.5, 0.85, 0.55, 0.5, 0.35], [0.7, 1.0, 0.75, 0.7, 0.35], [0.73, 0.0, 0.0, 0.0, 0.0], [0.82, 0.0, 0.0, 0.0, 0.0], [0.85, 0.95, 0.8, 0.6, 0.6], [1.0, 0.95, 0.8, 0.6, 0.6]], window_center = 0.5, window_width = 1.0";

fn volumes() -> String {
    "[[node]]\nid = 1\nkind = \"volume\"\nparams = { file = \"head_mr.nii.gz\", modality = \"mr-t1\" }\n\
     [[node]]\nid = 2\nkind = \"volume\"\nparams = { file = \"head_ct.nii.gz\", modality = \"ct\" }\n\
     [[node]]\nid = 5\nkind = \"volume\"\nparams = { file = \"head_vessels.nii.gz\", modality = \"tof-mra\" }\n"
        .to_string()
}

fn chain(id: u32, input: u32, tf: &str) -> String {
    format!(
        "[[node]]\nid = {id}\nkind = \"classify.lut1d\"\ninputs = {{ in = {input} }}\nparams = {{ {tf} }}\n\
         [[node]]\nid = {}\nkind = \"shade.phong\"\ninputs = {{ in = {id} }}\n",
        id + 1
    )
}

fn blending() -> String {
    format!(
        "{HEADER}{}{}{}{}[[node]]\nid = 20\nkind = \"combine.linear\"\ninputs = {{ in = [4, 7, 11] }}\n\
         [[node]]\nid = 21\nkind = \"composite.front_to_back\"\ninputs = {{ in = 20 }}\n",
        volumes(),
        chain(3, 1, MR_TF),
        chain(6, 5, "tf = \"red\", window_center = 0.5, window_width = 0.6"),
        chain(10, 2, "tf = \"ct_bone\", window_center = 1500.0, window_width = 1000.0, opacity = 0.3"),
    )
}

fn skull_peeling() -> String {
    format!(
        "{HEADER}{}{}{}[[node]]\nid = 20\nkind = \"combine.linear\"\ninputs = {{ in = [4, 7] }}\n\
         [[node]]\nid = 21\nkind = \"composite.skull_peeling\"\ninputs = {{ in = 20, bone = 2 }}\nparams = {{ t2 = 16.0 }}\n",
        volumes(),
        chain(3, 1, MR_TF),
        chain(6, 5, "tf = \"red\", window_center = 0.5, window_width = 0.6"),
    )
}

fn segmented(kind: &str) -> String {
    let iso = |v: &str| if kind == "classify.smooth_boundaries" { format!(", boundary_iso = {v}") } else { String::new() };
    format!(
        "{HEADER}{}[[node]]\nid = 8\nkind = \"volume\"\nparams = {{ file = \"head_labels.nii\", modality = \"label\", interpolation = \"nearest\" }}\n\
         [[node]]\nid = 10\nkind = \"{kind}\"\ninputs = {{ in = 8, volume0 = 2, volume1 = 1, volume2 = 5 }}\n[node.params]\nobjects = [\n\
         {{ name = \"scalp\", labels = [1], volume = 1, tf = \"gray\", visible = false }},\n\
         {{ name = \"bone\", labels = [2], volume = 0, tf = \"ct_bone\", window_center = 1500.0, window_width = 1000.0, mode = \"shaded\", clip_min = [-200.0, -200.0, 10.0]{} }},\n\
         {{ name = \"brain\", labels = [3], volume = 1, {MR_TF}, mode = \"shaded\"{} }},\n\
         {{ name = \"vessels\", labels = [4], volume = 2, tf = \"red\", window_center = 0.5, window_width = 0.6, mode = \"mip\"{} }},\n]\n\
         [[node]]\nid = 20\nkind = \"combine.linear\"\ninputs = {{ in = [10] }}\n\
         [[node]]\nid = 21\nkind = \"composite.front_to_back\"\ninputs = {{ in = 20 }}\n",
        volumes(),
        iso("1000.0"),
        iso("0.45"),
        iso("0.5"),
    )
}

/// The object-ID map of the head: from the CT, MR and vessels on their common grid.
fn labels(ct: &Phantom, mr: &Phantom, vessels: &[f32]) -> Phantom {
    let mut out = ct.clone();
    for (i, l) in out.values.iter_mut().enumerate() {
        *l = if vessels[i] > 0.5 {
            4.0
        } else if ct.values[i] > 1000.0 {
            2.0
        } else if mr.values[i] >= 0.8 {
            1.0
        } else if mr.values[i] >= 0.45 {
            3.0
        } else {
            0.0
        };
    }
    out
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let size: u32 = args.first().map(|s| s.parse().map_err(|_| "SIZE: a number")).transpose()?.unwrap_or(192);
    let rounds: usize = args.get(1).map(|s| s.parse().map_err(|_| "ROUNDS: a number")).transpose()?.unwrap_or(2);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    for f in ["head_ct.nii.gz", "head_mr.nii.gz", "head_vessels.nii.gz"] {
        std::fs::copy(root.join("data/phantoms").join(f), dir.path().join(f)).map_err(|e| e.to_string())?;
    }
    // The committed phantoms come from the same deterministic generator.
    let (ct, mr) = head(96, 2.0, HeadFeatures { skull_base: true, ..Default::default() });
    let vessels = volgraph::volume::load(&root.join("data/phantoms/head_vessels.nii.gz")).map_err(|e| e.to_string())?;
    labels(&ct, &mr, &vessels.frame_f32(0)).write_nifti(&dir.path().join("head_labels.nii")).map_err(|e| e.to_string())?;

    let reg = Registry::builtin().map_err(|d| d.to_string())?;
    let methods = [
        ("multi-volume blending", blending()),
        ("skull peeling", skull_peeling()),
        ("segmented multi-volumes", segmented("classify.objects")),
        ("smooth segmented multi-volumes", segmented("classify.smooth_boundaries")),
    ];
    let mut graphs = Vec::new();
    for (name, text) in &methods {
        let path = dir.path().join(format!("{}.toml", name.replace(' ', "_")));
        std::fs::write(&path, text.replace("SIZE", &size.to_string())).map_err(|e| e.to_string())?;
        graphs.push(graph_file::load(&path).map_err(|d| d.render(&[]))?);
    }
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); methods.len()];
    for round in 0..rounds {
        for (i, g) in graphs.iter().enumerate() {
            let report = measure(g, &reg, &BenchSpec { frames: 3, ..BenchSpec::default() }).map_err(|e| e.to_string())?;
            let ms = report.median_frame_ms.ok_or("no frame time")?;
            eprintln!("round {round}: {} {ms:.0} ms ({})", methods[i].0, report.device);
            times[i].push(ms);
        }
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    let blend = median(&times[0]);
    println!("| method | frame ms ({size}², {rounds} rounds) | ratio to blending |");
    println!("|---|---|---|");
    for (i, (name, _)) in methods.iter().enumerate() {
        let t: Vec<String> = times[i].iter().map(|x| format!("{x:.0}")).collect();
        println!("| {name} | {} | {:.2} |", t.join(" / "), median(&times[i]) / blend);
    }
    Ok(())
}

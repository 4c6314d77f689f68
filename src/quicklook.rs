//! Quick look: a default graph for volume files, so nobody has to write a
//! graph to see a file (`volgraph render FILE... --mode mip --view axial`).
//! One subtree per file: volume → classify.lut1d (the modality preset's
//! window and table) → shade.phong (DVR only) → one combine → the composite
//! of the chosen mode.
//!
//! Views follow the neurological convention: **axial** looks down from above
//! (anterior at the top, the patient's left on the image's left), **coronal**
//! looks from behind (superior at the top, left on the left), **sagittal**
//! looks from the patient's left (superior at the top, anterior on the left).
//! With `--ortho`, an axis view and no `--size`, the image has one pixel per
//! in-plane voxel of the first volume and the volume fills it exactly.

use crate::graph::{Node, NodeSpans, Projection, SceneGraph, StepUnit};
use crate::registry::Registry;
use crate::value::Value;
use crate::volume::{ModalityHint, Volume};
use glam::{DVec3, DVec4};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    Dvr,
    Mip,
    Minip,
    Avg,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum View {
    Axial,
    Coronal,
    Sagittal,
    #[value(name = "3d")]
    ThreeD,
}

#[derive(Debug, Clone)]
pub struct QuickLook {
    pub mode: Mode,
    pub view: View,
    pub ortho: bool,
    /// Window of the first volume, as (low, high) data values.
    pub window: Option<(f64, f64)>,
    /// Preset name for every file, instead of guessing.
    pub modality: Option<String>,
    pub size: Option<[u32; 2]>,
}

/// The preset a file gets when none is named.
pub fn guess_modality(v: &Volume, reg: &Registry) -> String {
    let hint = match v.kind_hint {
        ModalityHint::Ct => Some("ct"),
        ModalityHint::Mr => Some("mr"),
        ModalityHint::Pet => Some("pet"),
        ModalityHint::Label => Some("label"),
        ModalityHint::Unknown => None,
    };
    if let Some(h) = hint
        && let Some(p) = reg.presets().find(|p| p.hint.as_deref() == Some(h))
    {
        return p.name.clone();
    }
    let (lo, hi) = v.value_range();
    if lo >= 0.0 && hi <= 1.0 && reg.preset("probability").is_some() {
        return "probability".into();
    }
    reg.presets().find(|p| p.hint.as_deref() == Some("mr")).map(|p| p.name.clone()).unwrap_or_else(|| "mr-t1".into())
}

/// The `q`-th percentiles (0–100) of a volume's first frame (NaNs ignored).
pub fn percentiles(v: &Volume, qs: &[f64]) -> Vec<f64> {
    let mut values: Vec<f32> = v.frame_f32(0).into_iter().filter(|x| !x.is_nan()).collect();
    if values.is_empty() {
        return qs.iter().map(|_| 0.0).collect();
    }
    values.sort_by(|a, b| a.total_cmp(b));
    qs.iter()
        .map(|q| {
            let pos = (q / 100.0).clamp(0.0, 1.0) * (values.len() - 1) as f64;
            values[pos.round() as usize] as f64
        })
        .collect()
}

fn world_box(v: &Volume) -> (DVec3, DVec3) {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for c in 0..8 {
        let ijk = DVec4::new(
            if c & 1 == 0 { -0.5 } else { v.dims[0] as f64 - 0.5 },
            if c & 2 == 0 { -0.5 } else { v.dims[1] as f64 - 0.5 },
            if c & 4 == 0 { -0.5 } else { v.dims[2] as f64 - 0.5 },
            1.0,
        );
        let w = (v.affine * ijk).truncate();
        lo = lo.min(w);
        hi = hi.max(w);
    }
    (lo, hi)
}

/// The in-plane voxel counts of `v` seen in an axis view: (width, height).
fn in_plane_dims(v: &Volume, view: View) -> Option<(usize, usize, f64, f64)> {
    // Which voxel axis runs along world x, y, z (largest affine component).
    let axis_of = |world: usize| -> usize {
        (0..3).max_by(|a, b| v.affine.col(*a)[world].abs().total_cmp(&v.affine.col(*b)[world].abs())).unwrap_or(world)
    };
    let (wx, wy) = match view {
        View::Axial => (0, 1),
        View::Coronal => (0, 2),
        View::Sagittal => (1, 2),
        View::ThreeD => return None,
    };
    let (ax, ay) = (axis_of(wx), axis_of(wy));
    Some((v.dims[ax], v.dims[ay], v.spacing[ax] as f64, v.spacing[ay] as f64))
}

/// Why no quick-look graph could be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QuickLookError {
    #[error("quick look needs at least one volume file")]
    NoFiles,
    #[error("unknown modality `{name}` (known: {})", known.join(", "))]
    UnknownModality { name: String, known: Vec<String> },
}

/// Builds the default graph. `graph_path` is where the graph notionally lives
/// (volume paths are written relative to its folder).
pub fn build(files: &[(PathBuf, &Volume)], q: &QuickLook, reg: &Registry, graph_path: &Path) -> Result<SceneGraph, QuickLookError> {
    let Some((_, first)) = files.first() else { return Err(QuickLookError::NoFiles) };
    let mut g = SceneGraph::new(graph_path);
    let mut next = 1u32;
    let mut add = |g: &mut SceneGraph, kind: &str, label: Option<String>, params: BTreeMap<String, Value>| -> u32 {
        let id = next;
        next += 1;
        let _ = g.add_node(Node { id, kind: kind.into(), label, params, spans: NodeSpans::default() });
        id
    };
    let mut chain_ends = Vec::new();
    for (i, (path, v)) in files.iter().enumerate() {
        let modality = match &q.modality {
            Some(m) => {
                if reg.preset(m).is_none() {
                    return Err(QuickLookError::UnknownModality {
                        name: m.clone(),
                        known: reg.presets().map(|p| p.name.clone()).collect(),
                    });
                }
                m.clone()
            }
            None => guess_modality(v, reg),
        };
        let preset = reg.preset(&modality).ok_or_else(|| QuickLookError::UnknownModality {
            name: modality.clone(),
            known: reg.presets().map(|p| p.name.clone()).collect(),
        })?;
        let rel = relative_to(path, graph_path.parent().unwrap_or(Path::new(".")));
        let mut vp = BTreeMap::new();
        vp.insert("file".into(), Value::Str(rel.to_string_lossy().into_owned()));
        vp.insert("modality".into(), Value::Str(modality.clone()));
        if modality == "label" {
            vp.insert("interpolation".into(), Value::Str("nearest".into()));
        }
        let label = path.file_name().map(|f| f.to_string_lossy().into_owned());
        let vol = add(&mut g, "volume", label, vp);
        let (center, width) = match (i, q.window) {
            (0, Some((lo, hi))) => ((lo + hi) / 2.0, (hi - lo).abs().max(1e-9)),
            _ => match preset.auto_window {
                Some((plo, phi)) => {
                    let p = percentiles(v, &[plo, phi]);
                    ((p[0] + p[1]) / 2.0, (p[1] - p[0]).abs().max(1e-9))
                }
                None => preset.window,
            },
        };
        let mut cp = BTreeMap::new();
        // Projections of the first volume show the windowed value itself.
        let tf = if q.mode != Mode::Dvr && i == 0 { Value::Str("gray_opaque".into()) } else { Value::Str(modality.clone()) };
        cp.insert("tf".into(), tf);
        cp.insert("window_center".into(), Value::Float(center));
        cp.insert("window_width".into(), Value::Float(width));
        let classify = add(&mut g, "classify.lut1d", None, cp);
        g.connect(vol, classify, "in");
        let end = if q.mode == Mode::Dvr {
            let shade = add(&mut g, "shade.phong", None, BTreeMap::new());
            g.connect(classify, shade, "in");
            shade
        } else {
            classify
        };
        chain_ends.push(end);
    }
    let combine = add(&mut g, if q.mode == Mode::Dvr { "combine.linear" } else { "combine.max" }, None, BTreeMap::new());
    for e in &chain_ends {
        g.connect(*e, combine, "in");
    }
    let composite_kind = match q.mode {
        Mode::Dvr => "composite.front_to_back",
        Mode::Mip => "composite.mip",
        Mode::Minip => "composite.minip",
        Mode::Avg => "composite.average",
    };
    let composite = add(&mut g, composite_kind, None, BTreeMap::new());
    g.connect(combine, composite, "in");

    // Camera framing the union of the volumes' boxes.
    let (mut lo, mut hi) = world_box(first);
    for (_, v) in files.iter().skip(1) {
        let (l, h) = world_box(v);
        lo = lo.min(l);
        hi = hi.max(h);
    }
    let (flo, fhi) = world_box(first);
    let center = if q.ortho { (flo + fhi) * 0.5 } else { (lo + hi) * 0.5 };
    let extent = hi - lo;
    let radius = extent.length() * 0.5;
    let (dir, up) = match q.view {
        View::Axial => (DVec3::Z, DVec3::Y),
        View::Coronal => (DVec3::NEG_Y, DVec3::Z),
        View::Sagittal => (DVec3::NEG_X, DVec3::Z),
        View::ThreeD => (DVec3::new(-0.55, 0.7, 0.45).normalize(), DVec3::Z),
    };
    let fov_y = 30.0f64;
    let dist = if q.ortho { radius * 2.0 + 10.0 } else { radius / (fov_y.to_radians() / 2.0).sin() * 1.05 };
    let eye = center + dir * dist;
    g.camera.eye = eye.as_vec3().to_array();
    g.camera.target = center.as_vec3().to_array();
    g.camera.up = up.as_vec3().to_array();
    g.camera.fov_y = fov_y as f32;
    g.camera.projection = if q.ortho { Projection::Orthographic } else { Projection::Perspective };
    let plane = in_plane_dims(first, q.view);
    g.scene.size = q.size.unwrap_or([512, 512]);
    match (q.ortho, plane) {
        (true, Some((w, h, sw, sh))) => {
            g.camera.ortho_height = (h as f64 * sh) as f32;
            g.camera.ortho_width = Some((w as f64 * sw) as f32);
            if q.size.is_none() {
                g.scene.size = [w as u32, h as u32];
            }
        }
        (true, None) => {
            g.camera.ortho_height = (radius * 2.0) as f32;
        }
        _ => {}
    }
    // Projections sample every voxel once (one voxel per step); DVR samples finer.
    g.scene.step = if q.mode == Mode::Dvr { 0.5 } else { 1.0 };
    g.scene.step_unit = StepUnit::Voxel;
    // An orthographic axis view's rays run along voxel columns: samples on
    // the ½ grid land on voxel centres, so a MIP is exactly each column's
    // maximum. Jitter would sample between centres and lower it.
    g.scene.jitter = !(q.ortho && plane.is_some());
    Ok(g)
}

/// `path` relative to `dir` when both can be made absolute, else `path` as given.
pub fn relative_to(path: &Path, dir: &Path) -> PathBuf {
    let (Ok(p), Ok(d)) = (std::path::absolute(path), std::path::absolute(dir)) else { return path.to_path_buf() };
    let pc: Vec<_> = p.components().collect();
    let dc: Vec<_> = d.components().collect();
    let common = pc.iter().zip(&dc).take_while(|(a, b)| a == b).count();
    if common == 0 {
        return p;
    }
    let mut out = PathBuf::new();
    for _ in common..dc.len() {
        out.push("..");
    }
    for c in &pc[common..] {
        out.push(c);
    }
    out
}

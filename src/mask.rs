//! View-independent skull peeling (Beyer et al. §5.2, last paragraph): the
//! volumes `pass.*` nodes compute on the GPU, and what they depend on.
//!
//! A pass node carries a *capture view* in its parameters (eye, center, up,
//! projection, fov_y / ortho_height, width × height pixels). Its compute module
//! ([`crate::compile::emit::emit_volume_pass`]) first runs the node's
//! `pass_depth` per capture pixel — for `pass.skull_mask`, skull peeling's own
//! state machine, storing the view depth dot(p − eye, forward) of the first
//! tissue sample the peel keeps (`T_FAR` when the ray keeps nothing) — then
//! voxelizes like a shadow map: each voxel of the grid input's grid, projected
//! into the capture image, is 1 (peeled) when it lies more than `bias` mm in
//! front of its pixel's depth, 0 otherwise and 0 outside the capture view. A
//! ray that keeps nothing (it misses the head, or crosses only skin and bone)
//! therefore peels its whole length, as skull peeling shows nothing there.
//!
//! The mask is a volume slot like any other (R32Float, the grid volume's dims
//! and affine), so it stays fixed to the head while the scene camera turns.
//! The renderer recomputes it only when [`key`] changes: the pass's
//! parameters (capture view, thresholds, bias; not `file`), the scene's
//! sampling settings, its input volumes (source, time, grid), their
//! transforms, and the pass code itself — never the scene camera, and never
//! by building a pipeline.
//!
//! With `file` set, the mask is saved with the case: written as NIfTI-1
//! (uint8 0/1, the grid's affine as sform) atomically (a temporary file in
//! the same folder, then a rename), with [`DESCRIP_TAG`] and the key in the
//! header's `descrip`. On the next run a file whose key matches is loaded
//! instead of recomputed; a stale one (another key) is recomputed and
//! rewritten. A file that is not a volgraph mask is never overwritten, and a
//! volgraph mask on another grid than the grid volume's is an error too (the
//! case's volume changed): both are reported on the node's `file` parameter.
//! [`stored`] and [`computed`] are that policy; the renderer only supplies
//! the computation (and may take its values back a frame later).

use crate::compile::plan::{ExtraSource, Plan, VolumePass};
use crate::diag::Code;
use crate::diag::Diagnostic;
use crate::encoding::{self, FrameData};
use crate::graph::{Camera, Projection, SceneGraph};
use crate::registry::{Registry, Stage};
use crate::value::{Typed, Value};
use crate::volume::{Volume, Voxels};
use glam::Mat4;
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The start of a mask file's NIfTI `descrip`; the key follows it.
pub const DESCRIP_TAG: &str = "volgraph mask ";

type Params = BTreeMap<String, Typed>;

/// Whether node `id` is a pass kind (its volume computed by a compute module).
pub fn is_pass(g: &SceneGraph, reg: &Registry, id: u32) -> bool {
    g.node(id).and_then(|n| reg.kind(&n.kind)).is_some_and(|k| k.stage == Stage::Pass)
}

fn floats(p: &Params, name: &str) -> Vec<f32> {
    match p.get(name) {
        Some(Typed::Floats(v)) => v.clone(),
        _ => Vec::new(),
    }
}

fn vec3(p: &Params, name: &str, or: [f32; 3]) -> [f32; 3] {
    match floats(p, name).as_slice() {
        [x, y, z] => [*x, *y, *z],
        _ => or,
    }
}

fn scalar(p: &Params, name: &str, or: f32) -> f32 {
    floats(p, name).first().copied().unwrap_or(or)
}

fn uint(p: &Params, name: &str) -> u32 {
    match p.get(name) {
        Some(Typed::U32(x)) => *x,
        _ => 0,
    }
}

/// The capture camera and image size in pass node parameters `p`.
pub fn capture(p: &Params) -> (Camera, [u32; 2]) {
    let cam = Camera {
        projection: if uint(p, "projection") == 1 { Projection::Perspective } else { Projection::Orthographic },
        eye: vec3(p, "eye", [300.0, 0.0, 0.0]),
        target: vec3(p, "center", [0.0; 3]),
        up: vec3(p, "up", [0.0, 0.0, 1.0]),
        fov_y: scalar(p, "fov_y", 30.0),
        ortho_height: scalar(p, "ortho_height", 250.0),
        ortho_width: None,
        ..Camera::default()
    };
    (cam, [uint(p, "width").max(1), uint(p, "height").max(1)])
}

/// The frame a volume pass runs with: its capture camera and image size, the
/// scene's sampling settings, and every slot's geometry (`volumes`, per slot).
pub fn capture_frame(g: &SceneGraph, p: &Params, volumes: &[&Volume]) -> FrameData {
    let (cam, size) = capture(p);
    encoding::frame_data_with(&cam, &g.scene, volumes, size)
}

/// The capture camera's view-projection (clip ← world).
pub fn clip_from_world(p: &Params) -> Mat4 {
    let (cam, size) = capture(p);
    encoding::camera_matrices(&cam, size).clip_from_world
}

/// The shadow-map bias (mm) of pass node parameters `p` (0 for a kind without one).
pub fn bias(p: &Params) -> f32 {
    scalar(p, "bias", 0.0)
}

/// Everything volume pass `vp`'s volume depends on, hashed (hex): equal
/// keys, equal volumes. `volumes` and `times` are per slot of `plan`.
pub fn key(plan: &Plan, g: &SceneGraph, reg: &Registry, vp: &VolumePass, volumes: &[&Volume], times: &[f32]) -> Result<String, Diagnostic> {
    let mut p = encoding::node_params(g, reg, vp.node)?;
    p.remove("file");
    let kind = reg.kind(&g.node(vp.node).map(|n| n.kind.clone()).unwrap_or_default()).map(|k| (k.name.clone(), k.body.clone()));
    let mut s = format!(
        "prelude:{}\nkind:{kind:?}\nparams:{p:?}\nstep:{:?} {:?} {:?}\n",
        blake3::hash(crate::registry::contract::PRELUDE.as_bytes()).to_hex(),
        g.scene.step,
        g.scene.step_unit,
        g.scene.opacity_unit
    );
    let grid = volumes[vp.slot];
    s.push_str(&format!("grid:{:?} {:?}\n", grid.dims, grid.affine.to_cols_array()));
    let mut transforms: Vec<u32> = vp.grid_transforms.clone();
    for e in &vp.extras {
        if let ExtraSource::Field { volume_slot, volume, transforms: ts } = &e.source {
            let v = volumes[*volume_slot];
            let interpolation = encoding::node_params(g, reg, *volume)?.get("interpolation").cloned();
            s.push_str(&format!(
                "{}: {} t={:?} {:?} {:?} {interpolation:?}\n",
                e.port,
                v.source.display(),
                times[*volume_slot],
                v.dims,
                v.affine.to_cols_array()
            ));
            transforms.extend(ts);
        }
    }
    for t in transforms {
        s.push_str(&format!("transform {t}: {:?}\n", encoding::node_params(g, reg, t)?));
    }
    let _ = plan;
    Ok(blake3::hash(s.as_bytes()).to_hex()[..32].to_string())
}

/// The `source` a derived volume carries: its source's path with
/// `#{kind}.{node}` appended, so that caches keyed by path never take it for
/// the volume it was derived from.
pub fn derived_source(source: &Path, kind: &str, node: u32) -> PathBuf {
    format!("{}#{kind}.{node}", source.display()).into()
}

/// A mask on `grid`'s grid holding `values` (x fastest), as derived by pass node `node` of `kind`.
pub fn mask_volume(grid: &Volume, kind: &str, node: u32, values: Vec<f32>) -> Volume {
    Volume {
        source: derived_source(&grid.source, kind, node),
        dims: grid.dims,
        frames: 1,
        spacing: grid.spacing,
        affine: grid.affine,
        voxels: Voxels::F32(values),
        slope: 1.0,
        intercept: 0.0,
        kind_hint: crate::volume::ModalityHint::Label,
        notices: Vec::new(),
        range_cache: Default::default(),
    }
}

/// Pass node `id`'s `file`, resolved against the graph's folder; `None` when empty.
pub fn file_of(g: &SceneGraph, id: u32) -> Option<PathBuf> {
    match g.node(id).and_then(|n| n.params.get("file")) {
        Some(Value::Str(f)) if !f.is_empty() => Some(g.resolve_path(f)),
        _ => None,
    }
}

/// What a pass's `file` holds.
#[derive(Debug)]
pub enum Stored {
    /// No file yet.
    Missing,
    /// A volgraph mask of another key: recompute and rewrite it.
    Stale,
    /// The mask for this key, on the grid.
    Fresh(Box<Volume>),
}

/// A diagnostic on pass node `id`'s `file` parameter.
fn file_error(g: &SceneGraph, id: u32, code: Code, msg: String) -> Diagnostic {
    let span = g.node(id).and_then(|n| n.spans.params.get("file").cloned().or(n.spans.node.clone()));
    Diagnostic::new(code, &g.path, msg).at(span, "the mask file").node(id)
}

/// The 348-byte NIfTI-1 header at the start of `path` (gzip or not).
fn read_header(path: &Path) -> std::io::Result<Vec<u8>> {
    let file = std::fs::File::open(path)?;
    let mut h = vec![0u8; 348];
    if path.extension().is_some_and(|e| e == "gz") {
        flate2::read::MultiGzDecoder::new(file).read_exact(&mut h)?;
    } else {
        std::io::BufReader::new(file).read_exact(&mut h)?;
    }
    Ok(h)
}

/// The key stored in a volgraph mask header, `None` for any other file.
fn stored_key(h: &[u8]) -> Option<String> {
    if h.len() < 348 || i32::from_le_bytes([h[0], h[1], h[2], h[3]]) != 348 {
        return None;
    }
    let d = &h[148..228];
    let end = d.iter().position(|b| *b == 0).unwrap_or(d.len());
    std::str::from_utf8(&d[..end]).ok()?.strip_prefix(DESCRIP_TAG).map(str::to_string)
}

/// Reads pass node `id`'s mask file `path` for `key` on `grid`'s grid (see the module docs).
pub fn read_stored(g: &SceneGraph, id: u32, path: &Path, grid: &Volume, key: &str) -> Result<Stored, Diagnostic> {
    if !path.exists() {
        return Ok(Stored::Missing);
    }
    let h = read_header(path)
        .map_err(|e| file_error(g, id, Code::MaskFileUnreadable, format!("cannot read the mask file `{}`: {e}", path.display())))?;
    let Some(stored) = stored_key(&h) else {
        return Err(file_error(
            g,
            id,
            Code::MaskFileUnreadable,
            format!("`{}` exists but is not a volgraph mask (no `{DESCRIP_TAG}…` descrip): it is not overwritten", path.display()),
        ));
    };
    let v =
        crate::volume::load(path).map_err(|e| file_error(g, id, Code::MaskFileUnreadable, format!("cannot load the mask file: {e}")))?;
    let same_affine =
        v.affine.to_cols_array().iter().zip(grid.affine.to_cols_array()).all(|(a, b)| (a - b).abs() <= 1e-3 * b.abs().max(1.0));
    if v.dims != grid.dims || !same_affine || v.frames != 1 {
        return Err(file_error(
            g,
            id,
            Code::MaskFileOtherGrid,
            format!(
                "the mask file `{}` is on a {}×{}×{} grid{}, but the mask's grid (`{}`) is {}×{}×{}: delete the file to recompute it",
                path.display(),
                v.dims[0],
                v.dims[1],
                v.dims[2],
                if same_affine { "" } else { " placed elsewhere" },
                grid.source.display(),
                grid.dims[0],
                grid.dims[1],
                grid.dims[2]
            ),
        ));
    }
    if stored != key {
        return Ok(Stored::Stale);
    }
    Ok(Stored::Fresh(Box::new(v)))
}

/// Writes `mask` (values 0/1) to `path` as NIfTI-1 uint8 with `key` in its
/// descrip, gzip-compressed for a `.gz` name: into a temporary file in the
/// same folder first, then renamed over `path`, so a reader never sees half a file.
pub fn write_stored(g: &SceneGraph, id: u32, path: &Path, mask: &Volume, key: &str) -> Result<(), Diagnostic> {
    let fail =
        |e: std::io::Error| file_error(g, id, Code::MaskFileUnwritable, format!("cannot write the mask file `{}`: {e}", path.display()));
    let mut h = vec![0u8; 352];
    let put_i16 = |h: &mut Vec<u8>, at: usize, v: i16| h[at..at + 2].copy_from_slice(&v.to_le_bytes());
    let put_f32 = |h: &mut Vec<u8>, at: usize, v: f32| h[at..at + 4].copy_from_slice(&v.to_le_bytes());
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    put_i16(&mut h, 40, 3);
    for a in 0..3 {
        let d = i16::try_from(mask.dims[a]).map_err(|_| fail(std::io::Error::other("a dimension exceeds NIfTI-1's 32767")))?;
        put_i16(&mut h, 42 + 2 * a, d);
    }
    for a in 3..7 {
        put_i16(&mut h, 42 + 2 * a, 1);
    }
    put_i16(&mut h, 70, 2); // uint8
    put_i16(&mut h, 72, 8);
    put_f32(&mut h, 76, 1.0);
    for a in 0..3 {
        put_f32(&mut h, 80 + 4 * a, mask.spacing[a]);
    }
    put_f32(&mut h, 108, 352.0);
    put_f32(&mut h, 112, 1.0);
    let descrip = format!("{DESCRIP_TAG}{key}");
    h[148..148 + descrip.len().min(79)].copy_from_slice(&descrip.as_bytes()[..descrip.len().min(79)]);
    put_i16(&mut h, 254, 1); // sform_code: scanner
    for r in 0..3 {
        for c in 0..4 {
            put_f32(&mut h, 280 + 16 * r + 4 * c, mask.affine.col(c)[r] as f32);
        }
    }
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend(mask.frame_f32(0).iter().map(|v| if *v > 0.5 { 1u8 } else { 0u8 }));
    let bytes = if path.extension().is_some_and(|e| e == "gz") {
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        enc.write_all(&h).map_err(fail)?;
        enc.finish().map_err(fail)?
    } else {
        h
    };
    crate::graph::file::write_atomic(path, &bytes).map_err(fail)
}

/// The mask pass node `id`'s `file` holds for `key` on `grid`'s grid
/// (`grid` as loaded: the mask's `source` derives from its path), or `None`
/// when the pass must compute it (no file, or one from another key or none
/// yet) and hand its values to [`computed`]. Any other file is an error on
/// `file` (see the module docs).
pub fn stored(g: &SceneGraph, id: u32, grid: &Volume, key: &str) -> Result<Option<Volume>, Diagnostic> {
    let Some(f) = file_of(g, id) else { return Ok(None) };
    Ok(match read_stored(g, id, &f, grid, key)? {
        Stored::Fresh(v) => Some(mask_volume(grid, &kind_of(g, id), id, v.frame_f32(0))),
        _ => None,
    })
}

/// The mask of `values` (the pass's output, x fastest) on `grid`'s grid,
/// written to the node's `file` atomically when one is set.
pub fn computed(g: &SceneGraph, id: u32, grid: &Volume, key: &str, values: Vec<f32>) -> Result<Volume, Diagnostic> {
    let mask = mask_volume(grid, &kind_of(g, id), id, values);
    if let Some(f) = file_of(g, id) {
        write_stored(g, id, &f, &mask, key)?;
    }
    Ok(mask)
}

fn kind_of(g: &SceneGraph, id: u32) -> String {
    g.node(id).map(|n| n.kind.clone()).unwrap_or_default()
}

/// Copies the scene camera into pass node `id`'s capture view ("Capture mask
/// from this view"): a parameter edit, which recomputes the mask and builds
/// no pipeline. Returns whether anything changed.
pub fn capture_view(g: &mut SceneGraph, id: u32) -> bool {
    let cam = g.camera.clone();
    let list = |v: [f32; 3]| Value::List(v.iter().map(|x| Value::Float(*x as f64)).collect());
    let projection = match cam.projection {
        Projection::Perspective => "perspective",
        Projection::Orthographic => "orthographic",
    };
    let Some(n) = g.node_mut(id) else { return false };
    let before = n.params.clone();
    n.params.insert("eye".into(), list(cam.eye));
    n.params.insert("center".into(), list(cam.target));
    n.params.insert("up".into(), list(cam.up));
    n.params.insert("projection".into(), Value::Str(projection.into()));
    n.params.insert("fov_y".into(), Value::Float(cam.fov_y as f64));
    n.params.insert("ortho_height".into(), Value::Float(cam.ortho_height as f64));
    for p in ["eye", "center", "up", "projection", "fov_y", "ortho_height"] {
        n.spans.params.remove(p);
    }
    n.params != before
}

//! The CPU reference ray caster: the oracle the GPU images are tested
//! against. It implements the same semantics as the generated shader —
//! camera rays through pixel centres, each volume's own box, samples at
//! `entry + (n + ½)·step`, hand-written trilinear interpolation (of each
//! volume at its node's `time`, blended from two frames as the renderer
//! uploads it), 256-texel LUT rows, opacity correction, early ray
//! termination — in plain Rust with glam, reading the same frame encoding
//! (`crate::encoding`) as the renderer and never the GPU code.
//!
//! Layout: one model per node kind in a file named like its WGSL body
//! (`clip/plane.rs` beside `nodes/clip/plane.wgsl`), implementing its
//! stage's trait ([`stages`]) over parameters decoded once into a struct of
//! its own; [`models`] registers them all, kind by kind; [`scene`] resolves a
//! planned graph into those models and [`cast`] marches the rays, stage by
//! stage. A graph using a kind without a model (a user kind from `--nodes`)
//! is an error ([`ReferenceError::Unmodelled`]), never a silent difference.
//! A volume pass's mask has its own oracle, [`volume_pass`]; [`render`]
//! takes whatever volume the caller puts in the pass's slot.

mod cast;
mod error;
pub mod models;
mod params;
mod prelude;
mod scene;
pub mod stages;
mod trace;
mod volume_pass;

mod classify;
mod clip;
mod combine;
mod composite;
mod control;
mod interval;
mod modulate;
mod pass;
mod ray;
mod section;
mod shade;
mod transform;
mod volume;

pub use error::ReferenceError;
pub use models::{Modelled, modelled, modelled_kinds};
pub use volume_pass::volume_pass;

use crate::compile::plan::Plan;
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::volume::Volume;
use glam::{Vec3, Vec4};

/// Renders `g` on the CPU; straight-alpha float RGBA per pixel, row by row.
pub fn render(g: &SceneGraph, reg: &Registry, plan: &Plan, volumes: &[&Volume], size: [u32; 2]) -> Result<Vec<Vec4>, ReferenceError> {
    let scene = scene::Scene::new(g, reg, plan, volumes, size)?;
    cast::cast(&scene, size, None).map(|(pixels, _)| pixels)
}

/// The world point a click on `pixel` of an image of `size` picks: where the
/// pixel's ray, exactly as this reference (and so the GPU) casts it, makes
/// the pixel's colour — clips, cuts, peeling, objects, lenses and all.
/// Accumulating composites: the last sample at which the accumulated opacity
/// rises through half its final value (after a peeling reset, in the layer
/// that shows); MIP / MinIP: the sample kept; average: the first sample
/// with any opacity; first hit: the hit. None where the pixel shows nothing.
pub fn pick(
    g: &SceneGraph,
    reg: &Registry,
    plan: &Plan,
    volumes: &[&Volume],
    size: [u32; 2],
    pixel: [u32; 2],
) -> Result<Option<Vec3>, ReferenceError> {
    if pixel[0] >= size[0] || pixel[1] >= size[1] {
        return Ok(None);
    }
    let scene = scene::Scene::new(g, reg, plan, volumes, size)?;
    let (_, trace) = cast::cast(&scene, size, Some(pixel))?;
    Ok(trace.pick())
}

/// The registration of a volume through `transforms` (from the volume
/// outwards): world ← the file's world, the matrix the ray caster samples
/// the volume through. The viewer's slices resample with it.
pub fn registration(g: &SceneGraph, reg: &Registry, transforms: &[u32]) -> Result<glam::Mat4, ReferenceError> {
    scene::registration(g, reg, transforms)
}

/// The 8-bit image the GPU's unorm target would hold for these colours.
pub fn to_image(pixels: &[Vec4], size: [u32; 2]) -> image::RgbaImage {
    let mut img = image::RgbaImage::new(size[0], size[1]);
    for (i, p) in pixels.iter().enumerate() {
        let q = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
        img.put_pixel(i as u32 % size[0], i as u32 / size[0], image::Rgba([q(p.x), q(p.y), q(p.z), q(p.w)]));
    }
    img
}

//! The stage contracts, on the CPU: one trait per stage, mirroring the WGSL
//! contracts of `crate::registry::contract` (`fn clip(pos, p) -> Clip`,
//! `fn classify(s, p) -> vec4f`, …). A node model implements its stage's
//! trait; [`super::models`] maps each kind to the function that builds it.

use super::params::NodeCtx;
use super::prelude::{FieldRef, FrameCtx, Ivs, Ray, Sample, Sampler};
use crate::encoding::FrameData;
use glam::{Vec2, Vec3, Vec4};

pub use super::error::Result;

/// The value an extra input arrives as per sample: another volume sampled
/// at the point, a field handle, or a control node's point / plane.
#[derive(Clone, Copy)]
pub enum Extra {
    Field(Sample),
    /// A `handle` field input (or an unconnected optional one: `field_none`).
    Handle(FieldRef),
    Plane {
        normal: Vec3,
        point: Vec3,
    },
    Point(Vec3),
}

/// The first extra as a sampled field (a clip's or classify's mask).
pub fn extra_field(x: &[Extra]) -> Sample {
    match x.first() {
        Some(Extra::Field(s)) => *s,
        _ => Sample::default(),
    }
}

/// The prelude's `Clip`: keep the sample?, distance to the cut, cut-face normal.
pub struct ClipResult {
    pub keep: bool,
    pub dist: f32,
    pub normal: Vec3,
}

pub trait Clip {
    fn clip(&self, pos: Vec3, extras: &[Extra]) -> ClipResult;
}

/// What `classify_object` reports (prelude `ObjectHit`): 1 + object index
/// (0: no segment), MIP segment or not, the value a MIP segment maximizes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Hit {
    pub id: u32,
    pub mip: bool,
    pub value: f32,
}

/// What a classify model reads besides the sample.
pub struct ClassifyCtx<'a> {
    /// The node's extra inputs, in port-name order.
    pub extras: &'a [Extra],
    /// The whole transfer-function atlas.
    pub atlas: &'a [Vec<[f32; 4]>],
    /// The chain's own field, as a handle (`needs = ["input_handle"]`).
    pub input: FieldRef,
    pub sample: Sampler<'a>,
    pub frame: &'a FrameData,
}

pub trait Classify {
    /// The sample's straight colour, and (segmented kinds) its segment.
    fn classify(&self, s: &Sample, ctx: &ClassifyCtx) -> (Vec4, Hit);
}

/// What shade and modulate models read besides the colour and the sample.
pub struct OpCtx<'a> {
    pub extras: &'a [Extra],
    pub atlas: &'a [Vec<[f32; 4]>],
    /// Towards the eye along the ray (−ray direction).
    pub view: Vec3,
    /// The scene's fixed light direction.
    pub light: Vec3,
}

/// A shade or modulate kind: colour in, colour out.
pub trait ColourOp {
    fn apply(&self, c: Vec4, s: &Sample, ctx: &OpCtx) -> Vec4;
}

pub trait Combine {
    fn combine(&self, cs: &[Vec4]) -> Vec4;
}

/// Which sample makes a pixel's colour, by composite kind (for picking).
#[derive(Default, Clone, Copy, PartialEq, Eq, Debug)]
pub enum PickRule {
    /// Accumulating kinds: where the opacity rises through half its final value.
    #[default]
    HalfOpacity,
    /// MIP: the most opaque sample.
    Brightest,
    /// MinIP: the least opaque sample.
    Darkest,
    /// Average: the first sample with any opacity.
    FirstOpaque,
    /// First hit: the sample it stopped at.
    FirstHit,
}

/// A composite's inputs besides the combined colour: its field inputs (a
/// CT deciding bone) and the chains whose colours its rgba inputs receive.
#[derive(Default)]
pub struct CompositeInputs {
    pub fields: Vec<FieldRef>,
    pub chains: Vec<usize>,
}

/// One composited sample.
pub struct Step<'a> {
    /// The combined straight colour.
    pub colour: Vec4,
    /// Every chain's colour at the sample (empty for a section).
    pub chains: &'a [Vec4],
    /// How many chains kept the sample (0: outside every chain).
    pub inside: u32,
    pub index: u32,
    pub pos: Vec3,
    pub hit: Hit,
    pub step: f32,
    pub opacity_unit: f32,
    pub sample: Sampler<'a>,
}

pub trait Composite {
    /// The state for one ray through `pixel` (pixel units) of an image of `size`.
    fn begin(&self, pixel: Vec2, size: Vec2) -> Box<dyn CompositeRay + '_>;
    fn pick_rule(&self) -> PickRule {
        PickRule::HalfOpacity
    }
}

pub trait CompositeRay {
    /// One sample; false ends the ray.
    fn step(&mut self, s: &Step) -> bool;
    /// The pixel's premultiplied colour.
    fn finish(&mut self) -> Vec4;
    /// The opacity accumulated so far (the kinds that accumulate).
    fn accumulated(&self) -> Option<f32> {
        None
    }
    /// A first-hit composite: whether it has stopped on a hit.
    fn has_hit(&self) -> bool {
        false
    }
}

/// What an interval node's extra inputs arrive as.
pub enum IntervalArg {
    Field(FieldRef),
    Intervals(Ivs),
}

/// What an interval model reads besides the ray: the frame, the volumes,
/// and the pixel with its pre-pass image (kinds with a `pre_pass`).
pub struct IntervalCtx<'a> {
    pub frame: &'a FrameCtx,
    pub sample: Sampler<'a>,
    pub pixel: (i32, i32),
    pub size: [u32; 2],
    /// This node's pre-pass image, one texel per pixel.
    pub pass: Option<&'a [Vec4]>,
}

pub trait Interval {
    fn interval(&self, ray: &Ray, ivs: &Ivs, args: &[IntervalArg], ctx: &IntervalCtx) -> Result<Ivs>;
    /// A kind with a `pre_pass`: its texel for the camera ray `ray`; and how
    /// far (pixels) the main pass reads around a pixel.
    fn pre_pass(&self, _ray: &Ray, _args: &[IntervalArg], _frame: &FrameCtx, _sample: Sampler) -> Option<Vec4> {
        None
    }
    fn pre_pass_reach(&self) -> i64 {
        0
    }
}

/// What a section arrives with: its field.
pub trait Section {
    /// Where the ray meets the section (< 0: never).
    fn t(&self, ray: &Ray) -> f32;
    /// Its straight colour at `t`.
    fn colour(&self, ray: &Ray, t: f32, volume: &FieldRef, atlas: &[Vec<[f32; 4]>], sample: Sampler) -> Vec4;
}

pub trait RayKind {
    /// The (possibly redirected) ray of a camera ray.
    fn ray(&self, camera: Ray, frame: &FrameCtx) -> Ray;
    /// A `focal` ray's premultiplied colour and where along it that colour
    /// was found (kinds with `ray_focal`).
    fn focal(
        &self,
        ray: &Ray,
        ivs: &Ivs,
        volume: &FieldRef,
        atlas: &[Vec<[f32; 4]>],
        frame: &FrameCtx,
        sample: Sampler,
    ) -> (Vec4, Option<Vec3>);
}

/// A volume node's sampling settings.
pub struct VolumeSettings {
    pub nearest: bool,
}

/// A pass kind's per-pixel depth: the ray parameter of the first sample
/// it keeps along the capture ray (`T_FAR`: none). Its field inputs arrive
/// by port name.
pub trait PassDepth {
    fn depth(
        &self,
        ray: &Ray,
        ivs: &Ivs,
        fields: &std::collections::BTreeMap<String, FieldRef>,
        frame: &FrameCtx,
        opacity_unit: f32,
        sample: Sampler,
    ) -> Result<f32>;
}

pub type Build<T> = fn(&NodeCtx) -> Result<T>;
pub type CompositeBuild = fn(&NodeCtx, CompositeInputs) -> Result<Box<dyn Composite>>;

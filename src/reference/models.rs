//! The kind → model table: every built-in kind the oracle models, with the
//! function that builds its model from a node's parameters, registered once.
//! A kind missing here (a user kind from `--nodes`) is [`Modelled::Missing`]:
//! the oracle refuses the graph with [`super::ReferenceError::Unmodelled`]
//! and callers take their approximate, labelled path. A test holds every
//! built-in kind of the registry to a model of its own stage.

use super::stages::{
    Build, Classify, Clip, ColourOp, Combine, CompositeBuild, Extra, Interval, PassDepth, RayKind, Section, VolumeSettings,
};
use super::{classify, clip, combine, composite, control, interval, modulate, pass, ray, section, shade, transform, volume};
use crate::registry::Stage;
use glam::Mat4;

/// How the oracle evaluates one kind: its stage, and how to build its model.
pub enum Model {
    Volume(Build<VolumeSettings>),
    Transform(Build<Mat4>),
    Control(Build<Extra>),
    Clip(Build<Box<dyn Clip>>),
    Classify(Build<Box<dyn Classify>>),
    Shade(Build<Box<dyn ColourOp>>),
    Modulate(Build<Box<dyn ColourOp>>),
    Combine(Build<Box<dyn Combine>>),
    Composite(CompositeBuild),
    Interval(Build<Box<dyn Interval>>),
    Section(Build<Box<dyn Section>>),
    Ray(Build<Box<dyn RayKind>>),
    Pass(Build<Box<dyn PassDepth>>),
}

impl Model {
    /// The stage the model implements (it must be its kind's).
    pub fn stage(&self) -> Stage {
        match self {
            Model::Volume(_) => Stage::Volume,
            Model::Transform(_) => Stage::Transform,
            Model::Control(_) => Stage::Control,
            Model::Clip(_) => Stage::Clip,
            Model::Classify(_) => Stage::Classify,
            Model::Shade(_) => Stage::Shade,
            Model::Modulate(_) => Stage::Modulate,
            Model::Combine(_) => Stage::Combine,
            Model::Composite(_) => Stage::Composite,
            Model::Interval(_) => Stage::Interval,
            Model::Section(_) => Stage::Section,
            Model::Ray(_) => Stage::Ray,
            Model::Pass(_) => Stage::Pass,
        }
    }
}

/// Whether the oracle models a kind.
pub enum Modelled {
    Present(&'static Model),
    /// No model: a user kind (the oracle refuses graphs that use it).
    Missing,
}

/// Every modelled kind, by name; each model lives in `<stage>/<name>.rs`
/// beside `nodes/<stage>/<name>.wgsl`.
static MODELS: &[(&str, Model)] = &[
    ("volume", Model::Volume(volume::volume::build)),
    ("transform", Model::Transform(transform::transform::build)),
    ("control.plane", Model::Control(control::plane::build)),
    ("control.point", Model::Control(control::point::build)),
    ("clip.plane", Model::Clip(clip::plane::build)),
    ("clip.box", Model::Clip(clip::r#box::build)),
    ("clip.mask", Model::Clip(clip::mask::build)),
    ("clip.sphere", Model::Clip(clip::sphere::build)),
    ("classify.lut1d", Model::Classify(classify::lut1d::build)),
    ("classify.lut2d", Model::Classify(classify::lut2d::build)),
    ("classify.masked", Model::Classify(classify::masked::build)),
    ("classify.objects", Model::Classify(classify::objects::build)),
    ("classify.smooth_boundaries", Model::Classify(classify::smooth_boundaries::build)),
    ("shade.phong", Model::Shade(shade::phong::build)),
    ("modulate.focus", Model::Modulate(modulate::focus::build)),
    ("modulate.probe", Model::Modulate(modulate::probe::build)),
    ("combine.linear", Model::Combine(combine::linear::build)),
    ("combine.max", Model::Combine(combine::max::build)),
    ("combine.opacity_color", Model::Combine(combine::opacity_color::build)),
    ("combine.threshold_override", Model::Combine(combine::threshold_override::build)),
    ("composite.front_to_back", Model::Composite(composite::front_to_back::build)),
    ("composite.mip", Model::Composite(composite::mip::build)),
    ("composite.minip", Model::Composite(composite::minip::build)),
    ("composite.average", Model::Composite(composite::average::build)),
    ("composite.first_hit", Model::Composite(composite::first_hit::build)),
    ("composite.opacity_peeling", Model::Composite(composite::opacity_peeling::build)),
    ("composite.skull_peeling", Model::Composite(composite::skull_peeling::build)),
    ("composite.clipped_skull_peeling", Model::Composite(composite::clipped_skull_peeling::build)),
    ("interval.plane", Model::Interval(interval::plane::build)),
    ("interval.box", Model::Interval(interval::r#box::build)),
    ("interval.sphere", Model::Interval(interval::sphere::build)),
    ("interval.convex", Model::Interval(interval::convex::build)),
    ("interval.union", Model::Interval(interval::union::build)),
    ("interval.cvr", Model::Interval(interval::cvr::build)),
    ("interval.curvilinear_crop", Model::Interval(interval::curvilinear_crop::build)),
    ("interval.idvr_frustum", Model::Interval(interval::idvr_frustum::build)),
    ("section.plane", Model::Section(section::plane::build)),
    ("ray.lens", Model::Ray(ray::lens::build)),
    ("pass.skull_mask", Model::Pass(pass::skull_mask::build)),
];

/// The model of kind `kind`, or [`Modelled::Missing`].
pub fn modelled(kind: &str) -> Modelled {
    match MODELS.iter().find(|(k, _)| *k == kind) {
        Some((_, m)) => Modelled::Present(m),
        None => Modelled::Missing,
    }
}

/// Every modelled kind's name, in table order.
pub fn modelled_kinds() -> impl Iterator<Item = &'static str> {
    MODELS.iter().map(|(k, _)| *k)
}

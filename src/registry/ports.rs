//! Port declarations of a node kind: the stage's own ports and a manifest's
//! extra inputs (fields, planes, points, intervals, chain colours), the WGSL
//! type a body receives each as, and the volumes derived from inputs.

use super::contract::Stage;

/// What flows along an edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum PortType {
    /// A volume's scalar field (volume → transform → clip → classify).
    Field,
    /// Colour and opacity per sample.
    Rgba,
    Ray,
    Intervals,
    /// A plane shared by several nodes (a master clip plane): prelude `struct Plane`.
    Plane,
    /// A point shared by several nodes (a focus of attention): prelude `struct Point`.
    Point,
    /// An opaque surface (a section plane of raw data) the composite embeds.
    Section,
}

impl PortType {
    pub fn name(self) -> &'static str {
        match self {
            PortType::Field => "field",
            PortType::Rgba => "rgba",
            PortType::Ray => "ray",
            PortType::Intervals => "intervals",
            PortType::Plane => "plane",
            PortType::Point => "point",
            PortType::Section => "section",
        }
    }

    pub fn parse(s: &str) -> Option<PortType> {
        [PortType::Field, PortType::Rgba, PortType::Ray, PortType::Intervals, PortType::Plane, PortType::Point, PortType::Section]
            .into_iter()
            .find(|t| t.name() == s)
    }

    /// For types a control node provides: the prelude struct and its fields
    /// (each filled from the control node's parameter of the same name).
    pub fn control_struct(self) -> Option<(&'static str, &'static [(&'static str, &'static str)])> {
        match self {
            PortType::Plane => Some(("Plane", &[("normal", "vec3f"), ("point", "vec3f")])),
            PortType::Point => Some(("Point", &[("pos", "vec3f")])),
            _ => None,
        }
    }

    /// The WGSL argument type an extra input of this type arrives as in a
    /// body of `stage`: a field is the chain's `Sample` at the current point
    /// for per-sample stages, and a `FieldRef` (a handle the body samples
    /// itself along the ray) for per-ray stages (interval, ray, section); for
    /// a composite, an rgba input is the per-sample colour of the chain that
    /// ends at its source (a classify, shade or modulate node).
    pub fn arg_type(self, stage: Stage) -> Option<&'static str> {
        let per_ray = matches!(stage, Stage::Interval | Stage::Ray | Stage::Section | Stage::Pass);
        match self {
            PortType::Rgba if stage == Stage::Composite => Some("vec4f"),
            PortType::Field if per_ray => Some("FieldRef"),
            PortType::Field => Some("Sample"),
            PortType::Intervals if stage == Stage::Interval => Some("Intervals"),
            _ => self.control_struct().map(|(s, _)| s),
        }
    }
}

impl PortSpec {
    /// The WGSL type the body receives this input as (see [`PortType::arg_type`];
    /// a `handle` field is a `FieldRef`).
    pub fn arg_type(&self, stage: Stage) -> Option<&'static str> {
        if self.handle { Some("FieldRef") } else { self.ty.arg_type(stage) }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct PortSpec {
    pub name: String,
    pub ty: PortType,
    /// Takes several sources (combine inputs, interval lists).
    pub multi: bool,
    pub required: bool,
    /// Declared by the manifest (beyond the stage's own ports): the body
    /// receives it as an extra argument after `p`, in name order.
    pub extra: bool,
    /// A field a per-sample body receives as a `FieldRef` (sampled where it
    /// likes) instead of a `Sample` at the point.
    pub handle: bool,
    /// The body reads a volume derived from this input's (on its grid), not
    /// the input itself; the renderer and the oracle compute it.
    pub derive: Option<Derivation>,
    pub doc: String,
}

/// A volume the renderer derives on the CPU from a node's field input
/// (`derive = "…"` on the input in the manifest), recomputed when the node's
/// parameters it depends on change — never a pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Derivation {
    /// Each inside voxel's Euclidean distance in mm to the surface of the
    /// region above `threshold` (see `crate::crop`). The kind must declare
    /// `threshold` (f32), `region` (enum whole / rect) and `rect` (vec4f).
    SurfaceDepth,
}

impl Derivation {
    pub const ALL: [Derivation; 1] = [Derivation::SurfaceDepth];

    /// The manifest's name for it.
    pub fn name(self) -> &'static str {
        match self {
            Derivation::SurfaceDepth => "surface_depth",
        }
    }

    /// The stage that may declare it, and the parameters (name, WGSL type)
    /// the derivation reads from the node.
    pub(super) fn requires(self) -> (Stage, &'static [(&'static str, &'static str)]) {
        match self {
            Derivation::SurfaceDepth => (Stage::Interval, &[("threshold", "f32"), ("region", "u32"), ("rect", "vec4f")]),
        }
    }
}

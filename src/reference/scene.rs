//! A planned graph resolved into node models — the oracle's twin of the
//! renderer's `Prepared`: the frame and the atlas from the encoding, each
//! volume slot's values at its node's `time`, one [`ChainModel`] per chain
//! with its clips, classify and colour operations, the combine and the
//! composite, and the per-ray nodes (rays, intervals, sections) with their
//! inputs. Built once per render; the cast reads it for every pixel.

use super::error::{ReferenceError, Result};
use super::models::{Model, Modelled, modelled};
use super::params::{NodeCtx, NodeParams};
use super::prelude::{FieldRef, FrameCtx, GradientGrid, Grid, field_none};
use super::stages::{Classify, Clip, ColourOp, Combine, Composite, CompositeInputs, Extra, Interval, RayKind, Section};
use crate::compile::plan::{ExtraInput, ExtraSource, Plan};
use crate::encoding::{self, FrameData};
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::volume::Volume;
use glam::{Mat4, Vec3};
use std::collections::BTreeMap;

/// A node's model and where its extra inputs are among its chain's extras.
pub struct Node<M> {
    pub model: M,
    pub extras: Vec<usize>,
}

/// How a chain's extra input is read per sample.
pub enum ExtraModel {
    /// Another volume, sampled at the point through its own registration.
    Field { slot: usize, m: Mat4, nearest: bool },
    /// The same value at every sample: a handle, or a control node's plane / point.
    Fixed(Extra),
}

/// One chain (volume → transforms → clips → classify → shade/modulate).
pub struct ChainModel {
    pub slot: usize,
    /// voxel ← world of the chain's volume, its registration included.
    pub m: Mat4,
    pub nearest: bool,
    /// Gradients from the precomputed texture instead of on the fly.
    pub precomputed: bool,
    /// The classify or a clip reads the gradient: computed before classifying.
    pub classify_gradient: bool,
    /// A colour operation reads it: computed after classifying, for visible samples only.
    pub ops_gradient: bool,
    pub clips: Vec<Node<Box<dyn Clip>>>,
    pub classify: Node<Box<dyn Classify>>,
    pub ops: Vec<Node<Box<dyn ColourOp>>>,
    pub extras: Vec<ExtraModel>,
    /// The chain's own field as a handle (kinds with `needs = ["input_handle"]`).
    pub input: FieldRef,
}

/// A per-ray node's extra input, resolved.
pub enum PerRayArg {
    Field(FieldRef),
    Intervals(u32),
    /// A composite's rgba input: the colour of chain `0` at the sample.
    Chain(usize),
}

pub struct IntervalNode {
    pub model: Box<dyn Interval>,
    pub args: Vec<PerRayArg>,
}

pub struct RayNode {
    pub model: Box<dyn RayKind>,
    /// Its volume, for the focal rays (kinds with `ray_focal`).
    pub volume: Option<FieldRef>,
}

pub struct SectionNode {
    pub model: Box<dyn Section>,
    pub volume: FieldRef,
}

pub struct Scene<'p> {
    pub plan: &'p Plan,
    pub frame: FrameData,
    pub fctx: FrameCtx,
    pub atlas: Vec<Vec<[f32; 4]>>,
    pub grids: Vec<Grid>,
    pub gradients: Vec<Option<GradientGrid>>,
    pub chains: Vec<ChainModel>,
    pub combine: Box<dyn Combine>,
    pub composite: Box<dyn Composite>,
    pub ray: Option<RayNode>,
    /// Interval nodes (nested ones too), by node.
    pub intervals: BTreeMap<u32, IntervalNode>,
    pub sections: Vec<SectionNode>,
    /// Interval nodes with a pre-pass, in plan order.
    pub pre_passes: Vec<u32>,
}

/// What resolving the plan needs from the graph.
struct Resolver<'a> {
    g: &'a SceneGraph,
    reg: &'a Registry,
    plan: &'a Plan,
    frame: &'a FrameData,
}

impl Resolver<'_> {
    fn kind(&self, id: u32) -> String {
        self.g.node(id).map(|n| n.kind.clone()).unwrap_or_default()
    }

    fn ctx(&self, id: u32) -> Result<NodeCtx> {
        let values = encoding::node_params(self.g, self.reg, id)?;
        let luts = self.plan.luts.iter().filter(|l| l.node == id).map(|l| (l.resource.clone(), l.row as usize)).collect();
        Ok(NodeCtx { params: NodeParams { node: id, kind: self.kind(id), values }, luts })
    }

    /// Node `id`'s model entry and build context.
    fn model(&self, id: u32) -> Result<(&'static Model, NodeCtx)> {
        match modelled(&self.kind(id)) {
            Modelled::Present(m) => Ok((m, self.ctx(id)?)),
            Modelled::Missing => Err(ReferenceError::Unmodelled { node: id, kind: self.kind(id) }),
        }
    }

    fn wrong_stage(&self, id: u32, wanted: &str) -> ReferenceError {
        ReferenceError::Inputs { node: id, kind: self.kind(id), message: format!("the plan uses it as a {wanted} node") }
    }

    /// Registration: world ← file world, the transforms from the volume outwards.
    fn registration(&self, transforms: &[u32]) -> Result<Mat4> {
        registration(self.g, self.reg, transforms)
    }

    fn nearest(&self, volume: u32) -> Result<bool> {
        let (Model::Volume(build), ctx) = self.model(volume)? else { return Err(self.wrong_stage(volume, "volume")) };
        Ok(build(&ctx)?.nearest)
    }

    /// voxel ← world of slot `slot` through `transforms`.
    fn voxel_from_world(&self, slot: usize, transforms: &[u32]) -> Result<Mat4> {
        Ok(self.frame.volumes[slot].voxel_from_world * self.registration(transforms)?.inverse())
    }

    fn field_ref(&self, slot: usize, volume: u32, transforms: &[u32]) -> Result<FieldRef> {
        let d = self.frame.volumes[slot].dims;
        Ok(FieldRef {
            slot,
            m: self.voxel_from_world(slot, transforms)?,
            dims: Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32),
            nearest: self.nearest(volume)?,
        })
    }

    fn per_ray_args(&self, node: u32, extras: &[ExtraInput]) -> Result<Vec<PerRayArg>> {
        extras
            .iter()
            .map(|e| match &e.source {
                ExtraSource::Field { volume_slot, volume, transforms } => {
                    Ok(PerRayArg::Field(self.field_ref(*volume_slot, *volume, transforms)?))
                }
                ExtraSource::Intervals { node } => Ok(PerRayArg::Intervals(*node)),
                ExtraSource::Chain { chain } => Ok(PerRayArg::Chain(*chain)),
                ExtraSource::Control { .. } | ExtraSource::Unconnected => Err(ReferenceError::Inputs {
                    node,
                    kind: self.kind(node),
                    message: format!("the reference does not model a control or unconnected input `{}` of a per-ray node", e.port),
                }),
            })
            .collect()
    }

    fn chain(&self, c: &crate::compile::plan::Chain) -> Result<ChainModel> {
        let needs_gradient = |id: u32| self.reg.kind(&self.kind(id)).is_some_and(|k| k.needs_gradient);
        let extras_of = |id: u32| c.extras.iter().enumerate().filter(|(_, e)| e.node == id).map(|(j, _)| j).collect::<Vec<_>>();
        let mut extras = Vec::new();
        for e in &c.extras {
            extras.push(match &e.source {
                ExtraSource::Field { volume_slot, volume, transforms } if e.handle => {
                    ExtraModel::Fixed(Extra::Handle(self.field_ref(*volume_slot, *volume, transforms)?))
                }
                ExtraSource::Unconnected => ExtraModel::Fixed(Extra::Handle(field_none())),
                ExtraSource::Field { volume_slot, volume, transforms } => ExtraModel::Field {
                    slot: *volume_slot,
                    m: self.voxel_from_world(*volume_slot, transforms)?,
                    nearest: self.nearest(*volume)?,
                },
                ExtraSource::Control { node, .. } => {
                    let (Model::Control(build), ctx) = self.model(*node)? else { return Err(self.wrong_stage(*node, "control")) };
                    ExtraModel::Fixed(build(&ctx)?)
                }
                ExtraSource::Intervals { .. } | ExtraSource::Chain { .. } => {
                    return Err(ReferenceError::Inputs {
                        node: e.node,
                        kind: self.kind(e.node),
                        message: "a chain node cannot take intervals or chain colours".into(),
                    });
                }
            });
        }
        let mut clips = Vec::new();
        for id in &c.clips {
            let (Model::Clip(build), ctx) = self.model(*id)? else { return Err(self.wrong_stage(*id, "clip")) };
            clips.push(Node { model: build(&ctx)?, extras: extras_of(*id) });
        }
        let (Model::Classify(build), ctx) = self.model(c.classify)? else { return Err(self.wrong_stage(c.classify, "classify")) };
        let classify = Node { model: build(&ctx)?, extras: extras_of(c.classify) };
        let mut ops = Vec::new();
        for id in &c.colour_ops {
            let (model, ctx) = self.model(*id)?;
            let build = match model {
                Model::Shade(b) | Model::Modulate(b) => b,
                _ => return Err(self.wrong_stage(*id, "shade or modulate")),
            };
            ops.push(Node { model: build(&ctx)?, extras: extras_of(*id) });
        }
        let precomputed = match c.gradient_mode {
            Some(n) => self.ctx(n)?.params.u32("gradient")? == 1,
            None => false,
        };
        let nearest = self.nearest(c.volume)?;
        let input = self.field_ref(c.volume_slot, c.volume, &c.transforms)?;
        Ok(ChainModel {
            slot: c.volume_slot,
            m: input.m,
            nearest,
            precomputed,
            classify_gradient: needs_gradient(c.classify) || c.clips.iter().any(|id| needs_gradient(*id)),
            ops_gradient: c.colour_ops.iter().any(|id| needs_gradient(*id)),
            clips,
            classify,
            ops,
            extras,
            input,
        })
    }
}

/// Registration of `transforms` (from the volume outwards): world ← file
/// world. Transform nodes read no tables, so no plan is needed.
pub(super) fn registration(g: &SceneGraph, reg: &Registry, transforms: &[u32]) -> Result<Mat4> {
    let mut m = Mat4::IDENTITY;
    for &t in transforms {
        let kind = g.node(t).map(|n| n.kind.clone()).unwrap_or_default();
        let build = match modelled(&kind) {
            Modelled::Present(Model::Transform(build)) => build,
            Modelled::Present(_) => {
                return Err(ReferenceError::Inputs { node: t, kind, message: "the plan uses it as a transform node".into() });
            }
            Modelled::Missing => return Err(ReferenceError::Unmodelled { node: t, kind }),
        };
        let values = encoding::node_params(g, reg, t)?;
        let ctx = NodeCtx { params: NodeParams { node: t, kind, values }, luts: BTreeMap::new() };
        m = build(&ctx)? * m;
    }
    Ok(m)
}

impl<'p> Scene<'p> {
    /// Resolves `plan` of `g` over `volumes` (one per slot) for images of `size`.
    pub fn new(g: &SceneGraph, reg: &Registry, plan: &'p Plan, volumes: &[&Volume], size: [u32; 2]) -> Result<Scene<'p>> {
        // Every kind first, so a user kind is reported as such.
        for inst in &plan.instances {
            if let Modelled::Missing = modelled(&inst.kind) {
                return Err(ReferenceError::Unmodelled { node: inst.node, kind: inst.kind.clone() });
            }
        }
        let frame = encoding::frame_data(g, plan, volumes, size);
        let r = Resolver { g, reg, plan, frame: &frame };
        let atlas = encoding::lut_rows(plan, g, reg)?;
        // Each volume at its node's `time` (a blend of two frames for a 4D
        // file), exactly the values the renderer uploads.
        let times = encoding::volume_times(plan, g, reg)?;
        let grids: Vec<Grid> = volumes
            .iter()
            .zip(&times)
            .map(|(v, t)| Grid { dims: [v.dims[0] as i32, v.dims[1] as i32, v.dims[2] as i32], values: v.time_f32(*t) })
            .collect();
        let chains = plan.chains.iter().map(|c| r.chain(c)).collect::<Result<Vec<_>>>()?;
        let gradients = (0..volumes.len())
            .map(|k| {
                chains
                    .iter()
                    .any(|c| c.slot == k && c.precomputed)
                    .then(|| GradientGrid { dims: grids[k].dims, values: encoding::central_gradients_at(volumes[k], times[k], |_| {}) })
            })
            .collect();
        let (Model::Combine(build), ctx) = r.model(plan.combine)? else { return Err(r.wrong_stage(plan.combine, "combine")) };
        let combine = build(&ctx)?;
        // The composite's extras (per_ray's last entry): its fields and rgba inputs.
        let mut inputs = CompositeInputs::default();
        if let Some(pr) = plan.per_ray.iter().find(|p| p.node == plan.composite) {
            for a in r.per_ray_args(plan.composite, &pr.extras)? {
                match a {
                    PerRayArg::Field(f) => inputs.fields.push(f),
                    PerRayArg::Chain(c) => inputs.chains.push(c),
                    PerRayArg::Intervals(_) => {}
                }
            }
        }
        let (Model::Composite(build), ctx) = r.model(plan.composite)? else { return Err(r.wrong_stage(plan.composite, "composite")) };
        let composite = build(&ctx, inputs)?;
        let mut intervals = BTreeMap::new();
        let mut ray = None;
        let mut sections = BTreeMap::new();
        for pr in &plan.per_ray {
            let args = r.per_ray_args(pr.node, &pr.extras)?;
            let first_field = args.iter().find_map(|a| if let PerRayArg::Field(f) = a { Some(*f) } else { None });
            match r.model(pr.node)? {
                (Model::Interval(build), ctx) => {
                    intervals.insert(pr.node, IntervalNode { model: build(&ctx)?, args });
                }
                (Model::Ray(build), ctx) => ray = Some(RayNode { model: build(&ctx)?, volume: first_field }),
                (Model::Section(build), ctx) => {
                    let volume = first_field.ok_or_else(|| ctx.inputs_error("its `volume` input is not a planned field"))?;
                    sections.insert(pr.node, SectionNode { model: build(&ctx)?, volume });
                }
                (Model::Composite(_), _) => {}
                _ => return Err(r.wrong_stage(pr.node, "per-ray")),
            }
        }
        // Sections composite in port order.
        let sections = plan.sections.iter().filter_map(|s| sections.remove(s)).collect();
        let pre_passes = plan.passes.iter().filter(|p| p.writes == "texture").filter_map(|p| p.node).collect();
        let fctx = FrameCtx { step: frame.step_mm, max_samples: frame.max_samples, forward: frame.forward };
        Ok(Scene { plan, frame, fctx, atlas, grids, gradients, chains, combine, composite, ray, intervals, sections, pre_passes })
    }

    /// Samples volume slot `slot` at voxel position `v`.
    pub fn sample(&self, slot: usize, v: Vec3, nearest: bool) -> f32 {
        if nearest { self.grids[slot].nearest(v) } else { self.grids[slot].trilinear(v) }
    }
}

//! The plan: what a checked graph compiles to, before any WGSL exists —
//! passes, volume slots, one stage chain per combine input, the uniform
//! layout of every node's parameters (WGSL alignment rules), the LUT atlas
//! rows, the bindings, and a hash of the structure for pipeline caching.
//! Parameter values play no part in any of it.

use super::wiring::{add_per_ray, build_chain, extra_inputs, field_transforms, field_volume};
use crate::diag::{Code, Diagnostic, Diagnostics};
use crate::graph::SceneGraph;
use crate::registry::{NodeKind, Registry, Stage};
use serde::Serialize;
use std::collections::BTreeMap;

/// Everything the emitter and the renderer need to know about a graph's structure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Plan {
    /// Render passes in execution order: volume passes (`writes` "volume":
    /// a `pass.*` node's mask, computed when its parameters change), pre-passes
    /// (`writes` "texture": an interval node's per-pixel texture), then the ray caster.
    pub passes: Vec<PassPlan>,
    /// Volume slot k ↔ texture binding `vol{k}` (group 1, binding k).
    pub volumes: Vec<VolumeSlot>,
    /// One chain per input of the combine node, in input order, then the
    /// chains of the composite's rgba inputs that the combine does not render.
    pub chains: Vec<Chain>,
    /// How many of `chains` the combine node reads (its `cs` array).
    #[serde(skip)]
    pub combine_inputs: usize,
    /// The composite's rgba inputs, in port-name order: the chain whose
    /// per-sample colour each receives.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub colour_extras: Vec<ColourExtra>,
    pub combine: u32,
    pub composite: u32,
    pub ray: Option<u32>,
    /// The interval nodes on the composite's `intervals` port, applied in
    /// this order, each to the chains it names (all chains when it names none).
    pub intervals: Vec<IntervalUse>,
    /// Section nodes on the composite's `sections` port, in port order.
    pub sections: Vec<u32>,
    /// Every per-ray node (interval — nested ones first —, ray, section) and
    /// where its extra inputs come from, in evaluation order.
    pub per_ray: Vec<PerRay>,
    /// `pass.*` nodes whose volume some node reads, in node order: each is
    /// its own compute module (see [`crate::compile::emit::emit_volume_pass`]).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub volume_passes: Vec<VolumePass>,
    /// Every node instance that has code, in id order, with its kind.
    pub instances: Vec<Instance>,
    pub uniform: UniformLayout,
    /// Rows of the transfer-function atlas, in row order.
    pub luts: Vec<LutSlot>,
    pub bindings: Vec<Binding>,
    /// Empty-space skipping: every chain's classify declares `[empty_space]`
    /// and every colour operation, the combine and the composite are
    /// `transparent_noop`, so the ray caster may jump over samples that no
    /// chain can make visible (the `skip_grid` binding; `scene.skip` turns it off).
    pub skip: bool,
    /// Hex digest of the structure (kinds, bodies, wiring, slot counts).
    pub structure_hash: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PassPlan {
    pub name: String,
    /// The interval node whose `pre_pass` this pass runs (none for the ray caster).
    pub node: Option<u32>,
    /// What the pass writes: `"image"` for the final ray-casting pass.
    pub writes: String,
}

/// A `pass.*` node: a volume computed on the GPU from a capture view of its
/// own, on the grid of its `grid` input, into volume slot `slot`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VolumePass {
    pub node: u32,
    /// The slot its volume fills (derived from `grid` by `node`).
    pub slot: usize,
    /// The volume whose grid the output takes, and that input's transforms
    /// (from the volume outwards): the output sits where that volume sits.
    pub grid: u32,
    pub grid_transforms: Vec<u32>,
    /// The pass's field inputs, in port-name order: the body's extra arguments.
    pub extras: Vec<ExtraInput>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VolumeSlot {
    pub node: u32,
    /// The `file` parameter as written (relative to the graph file).
    pub file: String,
    /// A derived volume: computed from volume `node` by this node's kind
    /// (`interval.curvilinear_crop`'s depth-from-surface volume on the CPU, see
    /// [`crate::crop`]; a `pass.*` node's mask on the GPU, on `node`'s grid,
    /// see [`crate::mask`]) and bound like any volume; `None` for a volume
    /// read from its file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub derived: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Chain {
    pub volume_slot: usize,
    pub volume: u32,
    /// Transform nodes from the volume outwards.
    pub transforms: Vec<u32>,
    pub clips: Vec<u32>,
    pub classify: u32,
    /// Shade and modulate nodes after classify, in application order.
    pub colour_ops: Vec<u32>,
    pub needs_gradient: bool,
    /// The node whose `gradient` parameter (central / precomputed) picks the
    /// chain's gradient source: the first gradient-using node that has one.
    pub gradient_mode: Option<u32>,
    /// Extra inputs of the chain's nodes (a mask volume, a master plane), in
    /// node order then port-name order: what the body's extra arguments are.
    pub extras: Vec<ExtraInput>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ColourExtra {
    pub port: String,
    /// The chain's end (classify, shade or modulate node).
    pub source: u32,
    /// Index into `chains`.
    pub chain: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IntervalUse {
    pub node: u32,
    /// Indices into `chains`.
    pub chains: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PerRay {
    pub node: u32,
    /// In port-name order: the body's extra arguments.
    pub extras: Vec<ExtraInput>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExtraInput {
    /// The node that takes the input, and the port.
    pub node: u32,
    pub port: String,
    pub source: ExtraSource,
    /// A per-sample body receives this field as a `FieldRef` (see `PortSpec::handle`).
    #[serde(skip_serializing_if = "is_false")]
    pub handle: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum ExtraSource {
    /// Another volume sampled at the same world point (through its transforms).
    Field { volume_slot: usize, volume: u32, transforms: Vec<u32> },
    /// A control node's parameters, packed into the prelude struct `ty`.
    Control { node: u32, ty: String },
    /// Another interval node's result on the same incoming intervals.
    Intervals { node: u32 },
    /// The per-sample colour of chain `chain` (a composite's rgba input).
    Chain { chain: usize },
    /// An optional field input left unconnected: a `FieldRef` that samples nothing.
    Unconnected,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Instance {
    pub node: u32,
    pub kind: String,
    pub stage: String,
    /// Where the node's parameter struct sits in the `Params` uniform, and
    /// the bytes it occupies there (a multiple of 16, as uniforms require).
    pub uniform_offset: u64,
    pub uniform_size: u64,
    /// The earlier instance of the same kind whose body (and parameter
    /// struct type) this one calls with its own parameters: one copy of a
    /// kind's code per shader, not one per instance, so naga parses and the
    /// driver compiles less. None: the instance emits its own body (the
    /// first of its kind, or a kind with per-instance module state).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub body_of: Option<u32>,
}

/// Layout of the `Params` uniform: one struct member `n{id}` per instance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UniformLayout {
    pub size: u64,
    pub fields: Vec<UniformField>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UniformField {
    pub node: u32,
    /// Parameter (or resource) name inside the node's struct.
    pub name: String,
    pub wgsl: String,
    /// Byte offset from the start of the `Params` buffer.
    pub offset: u64,
    pub size: u64,
    pub source: FieldSource,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum FieldSource {
    Param,
    /// The first atlas row of a LUT resource.
    LutRow(u32),
    /// Filler for a kind without uniform parameters.
    Unused,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LutSlot {
    pub node: u32,
    pub resource: String,
    /// The tf / tf2d parameter it is rasterized from.
    pub param: String,
    /// First atlas row, and how many rows it takes (1 for a lut1d,
    /// `LUT2D_ROWS` for a lut2d: one row per gradient-magnitude step).
    pub row: u32,
    pub rows: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Binding {
    pub group: u32,
    pub binding: u32,
    pub name: String,
    pub what: String,
}

/// Plans a graph that has passed `check`. Shapes the compiler cannot build
/// (a combine that does not feed the composite, a classify whose input does
/// not lead back to one volume…) are reported on the offending node.
/// The kind of node `id` of a graph `check` passed, `id` taken from the
/// graph or its plan: the node exists and names a kind of `reg` (`check`
/// reports E001 otherwise), so neither lookup can fail.
pub(crate) fn kind_of<'r>(g: &SceneGraph, reg: &'r Registry, id: u32) -> &'r NodeKind {
    reg.kind(&g.node(id).expect("checked node").kind).expect("checked kind")
}

pub fn plan(g: &SceneGraph, reg: &Registry) -> Result<Plan, Diagnostics> {
    let mut d = Diagnostics::default();
    let kind_of = |id: u32| kind_of(g, reg, id);
    let err = |id: u32, code: Code, msg: String| {
        Diagnostic::new(code, &g.path, msg).at(g.node(id).and_then(|n| n.spans.node.clone()), "here").node(id)
    };
    let composite = g.nodes().find(|n| kind_of(n.id).stage == Stage::Composite).map(|n| n.id).expect("check ensures one composite");
    let combine_src = g.inputs(composite, "in");
    let combine = combine_src[0];
    if kind_of(combine).stage != Stage::Combine {
        return Err(Diagnostics(vec![err(
            composite,
            Code::CompositeNotFromCombine,
            format!("the composite's input must come straight from a combine node; node {combine} is `{}`", kind_of(combine).name),
        )]));
    }
    let ray = g.inputs(composite, "ray").first().copied();
    // A section listed twice is one surface: drawn once (its code is per node).
    let mut sections = g.inputs(composite, "sections");
    let mut listed = std::collections::BTreeSet::new();
    sections.retain(|s| listed.insert(*s));

    let mut volumes: Vec<VolumeSlot> = Vec::new();
    let mut chains = Vec::new();
    for src in g.inputs(combine, "in") {
        if let Some(c) = build_chain(g, reg, src, &mut volumes, &mut d) {
            chains.push(c);
        }
    }
    let combine_inputs = chains.len();
    // The composite's rgba inputs: each names a chain's end, built like the
    // combine's chains (after them) and handed to the composite per sample.
    let mut colour_extras = Vec::new();
    for port in kind_of(composite).extra_inputs().filter(|p| p.ty == crate::registry::PortType::Rgba) {
        let src = g.inputs(composite, &port.name)[0];
        if !matches!(kind_of(src).stage, Stage::Classify | Stage::Shade | Stage::Modulate) {
            d.push(err(
                composite,
                Code::RgbaNotChainEnd,
                format!(
                    "input `{}` must be the end of a colour chain (a classify, shade or modulate node); node {src} is `{}`",
                    port.name,
                    kind_of(src).name
                ),
            ));
            continue;
        }
        let Some(c) = build_chain(g, reg, src, &mut volumes, &mut d) else { continue };
        // A chain the combine already renders is not sampled twice.
        let chain = match chains.iter().position(|x| *x == c) {
            Some(i) => i,
            None => {
                chains.push(c);
                chains.len() - 1
            }
        };
        colour_extras.push(ColourExtra { port: port.name.clone(), source: src, chain });
    }
    // Interval nodes: which chains each cuts, and (depth first) the interval
    // nodes they read, so each is evaluated after its inputs.
    let mut intervals = Vec::new();
    let mut per_ray: Vec<PerRay> = Vec::new();
    for node in g.inputs(composite, "intervals") {
        let mut targets = Vec::new();
        for src in g.inputs(node, "apply_to") {
            let volume = field_volume(g, reg, src);
            if kind_of(volume).stage != Stage::Volume {
                d.push(err(
                    node,
                    Code::FieldNotFromVolume,
                    format!("`apply_to` must name volumes (through transforms only); node {volume} is `{}`", kind_of(volume).name),
                ));
                continue;
            }
            let hits: Vec<usize> = chains.iter().enumerate().filter(|(_, c)| c.volume == volume).map(|(i, _)| i).collect();
            if hits.is_empty() {
                d.push(err(
                    node,
                    Code::ApplyToNotRendered,
                    format!("`apply_to` names volume {volume}, which no chain of the combine node renders"),
                ));
            }
            targets.extend(hits);
        }
        if g.inputs(node, "apply_to").is_empty() {
            targets = (0..chains.len()).collect();
        }
        targets.sort();
        targets.dedup();
        add_per_ray(g, reg, node, &mut per_ray, &mut volumes, &mut d, 0);
        intervals.push(IntervalUse { node, chains: targets });
    }
    // The composite's extra inputs (a CT deciding bone for skull peeling) are
    // read at every sample, through the same field handles as per-ray nodes.
    for node in ray.iter().chain(&sections) {
        add_per_ray(g, reg, *node, &mut per_ray, &mut volumes, &mut d, 0);
    }
    let extras = extra_inputs(g, reg, composite, &mut volumes, &colour_extras, &mut d);
    per_ray.push(PerRay { node: composite, extras });
    // Volume passes: every slot a pass node derives (its readers made it),
    // with the pass's own inputs (volumes, which may add slots).
    let mut volume_passes: Vec<VolumePass> = Vec::new();
    let mut k = 0;
    while k < volumes.len() {
        if let Some(node) = volumes[k].derived.filter(|n| kind_of(*n).stage == Stage::Pass) {
            let grid = volumes[k].node;
            let grid_port = kind_of(node).grid.clone().unwrap_or_default();
            let grid_transforms = field_transforms(g, reg, g.inputs(node, &grid_port)[0]);
            let extras = extra_inputs(g, reg, node, &mut volumes, &[], &mut d);
            volume_passes.push(VolumePass { node, slot: k, grid, grid_transforms, extras });
        }
        k += 1;
    }
    volume_passes.sort_by_key(|v| v.node);
    if !d.is_empty() {
        return Err(d);
    }

    // Instances with code or uniforms: every node on the drawn path, id order.
    let mut used: Vec<u32> = chains
        .iter()
        .flat_map(|c| {
            [c.volume, c.classify]
                .into_iter()
                .chain(c.transforms.iter().copied())
                .chain(c.clips.iter().copied())
                .chain(c.colour_ops.iter().copied())
        })
        .chain([combine, composite])
        .chain(per_ray.iter().map(|r| r.node))
        .chain(volume_passes.iter().flat_map(|v| [v.node, v.grid].into_iter().chain(v.grid_transforms.iter().copied())))
        .chain(
            chains
                .iter()
                .flat_map(|c| c.extras.iter())
                .chain(per_ray.iter().flat_map(|r| r.extras.iter()))
                .chain(volume_passes.iter().flat_map(|v| v.extras.iter()))
                .flat_map(|e| match &e.source {
                    ExtraSource::Field { volume, transforms, .. } => {
                        [*volume].into_iter().chain(transforms.iter().copied()).collect::<Vec<_>>()
                    }
                    ExtraSource::Control { node, .. } | ExtraSource::Intervals { node } => vec![*node],
                    ExtraSource::Chain { .. } | ExtraSource::Unconnected => vec![],
                }),
        )
        .collect();
    used.sort();
    used.dedup();
    let mut instances: Vec<Instance> = used
        .iter()
        .map(|id| Instance {
            node: *id,
            kind: kind_of(*id).name.clone(),
            stage: kind_of(*id).stage.name().into(),
            uniform_offset: 0,
            uniform_size: 0,
            body_of: None,
        })
        .collect();
    share_bodies(&mut instances, |id| kind_of(id));

    let (uniform, luts) = super::layout::uniform_layout(g, reg, &mut instances);

    let mut bindings = vec![
        Binding { group: 0, binding: 0, name: "frame".into(), what: "uniform Frame (camera, sizes, volume geometry)".into() },
        Binding { group: 0, binding: 1, name: "params".into(), what: "uniform Params (every node's parameters)".into() },
        Binding { group: 0, binding: 2, name: "lut_atlas".into(), what: "texture_2d<f32> transfer-function atlas".into() },
    ];
    for (k, v) in volumes.iter().enumerate() {
        bindings.push(Binding {
            group: 1,
            binding: k as u32,
            name: format!("vol{k}"),
            what: match v.derived {
                Some(d) => format!("texture_3d<f32> derived from node {} by node {d}", v.node),
                None => format!("texture_3d<f32> of node {}", v.node),
            },
        });
    }
    for k in gradient_slots(&chains) {
        bindings.push(Binding {
            group: 2,
            binding: k as u32,
            name: format!("grad{k}"),
            what: format!("texture_3d<f32> precomputed gradients of node {} (1×1×1 while unused)", volumes[k].node),
        });
    }

    // Passes: each interval node with a `pre_pass` writes a texture (group 3)
    // before the ray caster runs.
    let mut passes: Vec<PassPlan> =
        volume_passes.iter().map(|v| PassPlan { name: format!("mask{}", v.node), node: Some(v.node), writes: "volume".into() }).collect();
    let mut prepasses = 0;
    for r in &per_ray {
        if kind_of(r.node).has_pass {
            bindings.push(Binding {
                group: 3,
                binding: prepasses,
                name: format!("pass{}", r.node),
                what: format!("texture_2d<f32> written by the pre-pass of node {} (one texel per pixel)", r.node),
            });
            passes.push(PassPlan { name: format!("pass{}", r.node), node: Some(r.node), writes: "texture".into() });
            prepasses += 1;
        }
    }
    passes.push(PassPlan { name: "raycast".into(), node: None, writes: "image".into() });

    let skip = !chains.is_empty()
        && colour_extras.is_empty()
        && kind_of(combine).transparent_noop
        && kind_of(composite).transparent_noop
        && chains.iter().all(|c| kind_of(c.classify).empty_space.is_some() && c.colour_ops.iter().all(|op| kind_of(*op).transparent_noop));
    if skip {
        bindings.push(Binding {
            group: 0,
            binding: 3,
            name: "skip_grid".into(),
            what: "storage array<u32>: per chain, each brick's distance to the nearest brick it may be visible in".into(),
        });
    }

    // The prelude is part of the structure: a shader built against another
    // prelude must never be taken from the cache.
    let mut structure = format!("prelude:{}\n", blake3::hash(crate::registry::contract::PRELUDE.as_bytes()).to_hex());
    for inst in &instances {
        let kind = kind_of(inst.node);
        structure.push_str(&format!("{}:{}:{}\n", inst.node, kind.name, blake3::hash(kind.body.as_bytes()).to_hex()));
        for p in &kind.params {
            structure.push_str(&format!("  {}:{:?}\n", p.name, p.ty));
        }
        for r in &kind.resources {
            structure.push_str(&format!("  res {}\n", r.name));
        }
    }
    structure.push_str(&format!(
        "{chains:?}|{combine}|{composite}|{ray:?}|{intervals:?}|{sections:?}|{per_ray:?}|{}|skip {skip}\n",
        volumes.len()
    ));
    if !colour_extras.is_empty() {
        structure.push_str(&format!("colour extras {colour_extras:?}\n"));
    }
    if !volume_passes.is_empty() {
        structure.push_str(&format!("{volume_passes:?}\n"));
    }
    let structure_hash = blake3::hash(structure.as_bytes()).to_hex()[..16].to_string();

    Ok(Plan {
        passes,
        volumes,
        chains,
        combine_inputs,
        colour_extras,
        combine,
        composite,
        ray,
        intervals,
        sections,
        per_ray,
        volume_passes,
        instances,
        uniform,
        luts,
        bindings,
        skip,
        structure_hash,
    })
}

/// Marks every instance whose kind an earlier instance already emits as
/// calling that one's body. Kinds are not shared whose body holds module
/// state (`var<private>`, `var<workgroup>`: two instances would share it) or
/// reads its object table through accessors bound to its own uniform member;
/// volume and pass kinds have no ray-caster body.
fn share_bodies<'r>(instances: &mut [Instance], kind_of: impl Fn(u32) -> &'r NodeKind) {
    let mut first: BTreeMap<&str, u32> = BTreeMap::new();
    for inst in instances.iter_mut() {
        let kind = kind_of(inst.node);
        let shareable = !matches!(kind.stage, Stage::Volume | Stage::Pass)
            && kind.objects_param().is_none()
            && !kind.body.contains("var<private>")
            && !kind.body.contains("var<workgroup>");
        if !shareable {
            continue;
        }
        match first.get(kind.name.as_str()) {
            Some(owner) => inst.body_of = Some(*owner),
            None => {
                first.insert(kind.name.as_str(), inst.node);
            }
        }
    }
}

impl Plan {
    /// The node whose namespaced body serves `node`'s calls (itself unless
    /// it shares an earlier instance's, see [`Instance::body_of`]).
    pub fn body_owner(&self, node: impl std::borrow::Borrow<u32>) -> u32 {
        let node = *node.borrow();
        match self.instances.binary_search_by_key(&node, |i| i.node) {
            Ok(i) => self.instances[i].body_of.unwrap_or(node),
            Err(_) => node,
        }
    }

    /// The WGSL name of `node`'s body function `name` (e.g. `n12_classify`).
    pub fn body_fn(&self, node: impl std::borrow::Borrow<u32>, name: &str) -> String {
        crate::registry::contract::instance_name(self.body_owner(node), name)
    }

    /// Rows the transfer-function atlas needs (at least one).
    pub fn lut_atlas_rows(&self) -> u32 {
        self.luts.last().map_or(1, |l| l.row + l.rows).max(1)
    }
}

/// Volume slots that may use a precomputed gradient texture, sorted.
pub fn gradient_slots(chains: &[Chain]) -> Vec<usize> {
    let mut v: Vec<usize> = chains.iter().filter(|c| c.gradient_mode.is_some()).map(|c| c.volume_slot).collect();
    v.sort();
    v.dedup();
    v
}

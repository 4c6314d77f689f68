//! Empty-space skipping on the GPU: a prepared graph's `skip_grid` storage
//! buffer and the brick ranges it is computed from (`crate::encoding::skip`).
//! The ranges are computed once per volume file and time, and kept by the
//! renderer across prepares (a structural edit does not recompute them); a
//! chain's grid is recomputed when its table, window or opacity changed
//! (not for another chain's edit) and the buffer rewritten — a buffer
//! write, never a pipeline.

use super::{Prepared, RenderError, Renderer};
use crate::compile::Plan;
use crate::encoding::skip::{BrickRanges, brick_dims, chain_grid, skip_words};
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::volume::Volume;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

/// Brick ranges by volume file and time, kept across prepares. An entry
/// holds the volume it was computed from and is used only for that very
/// volume (a file reloaded with other contents gets new ranges).
#[derive(Default)]
pub(super) struct RangeCache {
    by_source: BTreeMap<(PathBuf, u32), (Arc<Volume>, Arc<BrickRanges>)>,
    /// How many times ranges were computed (not taken from the cache).
    computed: u64,
}

/// Entries kept at most; past it the cache starts again (ranges are cheap to recompute).
const RANGE_CACHE_ENTRIES: usize = 32;

impl RangeCache {
    fn get(&mut self, v: &Arc<Volume>, t: f32) -> Arc<BrickRanges> {
        let key = (v.source.clone(), t.to_bits());
        if let Some((held, ranges)) = self.by_source.get(&key)
            && Arc::ptr_eq(held, v)
        {
            return ranges.clone();
        }
        if self.by_source.len() >= RANGE_CACHE_ENTRIES {
            self.by_source.clear();
        }
        let ranges = Arc::new(BrickRanges::of(&v.time_f32(t), v.dims));
        self.computed += 1;
        self.by_source.insert(key, (v.clone(), ranges.clone()));
        ranges
    }
}

pub(super) struct SkipState {
    pub buffer: wgpu::Buffer,
    /// Per volume slot a chain reads: the time its ranges were computed at, and the ranges.
    ranges: Vec<Option<(f32, Arc<BrickRanges>)>>,
    /// Per chain, the digest of what its grid was last computed from
    /// ([`chain_inputs`]) and the grid: an edit that changes none of it (a
    /// shading parameter, a clip, another chain's table) leaves it as it is,
    /// and the buffer is rewritten only when some chain's grid changed.
    chains: Vec<Option<(blake3::Hash, Vec<u8>)>>,
    /// How many chain grids were computed so far.
    pub grid_computes: u64,
}

impl SkipState {
    /// The buffer, sized for the plan's chains over `volumes`; ranges come with the first update.
    pub fn new(device: &wgpu::Device, plan: &Plan, volumes: &[Arc<Volume>]) -> SkipState {
        let grids: Vec<Vec<u8>> = plan
            .chains
            .iter()
            .map(|c| {
                let [bx, by, bz] = brick_dims(volumes[c.volume_slot].dims);
                vec![0u8; bx * by * bz]
            })
            .collect();
        let words = skip_words(&grids).len() as u64;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("skip grid"),
            size: 4 * words,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        SkipState { buffer, ranges: vec![None; volumes.len()], chains: vec![None; plan.chains.len()], grid_computes: 0 }
    }
}

/// Samples one frame's rays ran and jumped over (empty-space skipping's
/// statistics, from the shader itself).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct SampleCounts {
    pub evaluated: u64,
    pub skipped: u64,
}

impl SampleCounts {
    /// The share of samples skipped (0 when there were none).
    pub fn skipped_fraction(&self) -> f64 {
        let all = self.evaluated + self.skipped;
        if all == 0 { 0.0 } else { self.skipped as f64 / all as f64 }
    }
}

impl Renderer {
    /// How many times brick ranges were computed from volume data (a
    /// parameter edit or a new prepare of the same volumes computes none).
    pub fn brick_range_computes(&self) -> u64 {
        self.brick_ranges.computed
    }

    /// Renders one frame of `size` with the plan's statistics shader
    /// (`crate::compile::emit::emit_statistics`, the same ray march counting
    /// its samples; its pipeline is built on the first call and kept with
    /// `p`) and sums each pixel's samples run and skipped; None when the plan
    /// does not skip.
    pub fn sample_counts(&self, p: &Prepared, g: &SceneGraph, reg: &Registry, size: [u32; 2]) -> Result<Option<SampleCounts>, RenderError> {
        if !p.compiled.plan.skip {
            return Ok(None);
        }
        let pipeline = match p.statistics.get() {
            Some(pipeline) => pipeline,
            None => {
                let wgsl = crate::compile::emit::emit_statistics(&p.compiled.plan, g, reg);
                let built = self.pipeline_like(p, &wgsl, "statistics shader")?;
                p.statistics.get_or_init(|| built)
            }
        };
        let img = self.render_image_with(pipeline, p, g, size);
        let mut counts = SampleCounts::default();
        for px in img?.pixels() {
            let [r, gg, b, a] = px.0.map(u64::from);
            counts.evaluated += r + 256 * gg;
            counts.skipped += b + 256 * a;
        }
        Ok(Some(counts))
    }

    /// Brings the skip grid up to date with `g` (`rows`: the LUT atlas just written).
    pub(super) fn sync_skip(
        &mut self,
        p: &mut Prepared,
        g: &SceneGraph,
        reg: &Registry,
        times: &[f32],
        rows: &[Vec<[f32; 4]>],
    ) -> Result<(), RenderError> {
        let Some(state) = p.skip.as_mut() else { return Ok(()) };
        for c in &p.compiled.plan.chains {
            let k = c.volume_slot;
            let v = &p.volumes[k];
            let t = v.clamp_time(times[k]);
            if state.ranges[k].as_ref().is_none_or(|(held, _)| *held != t) {
                state.ranges[k] = Some((t, self.brick_ranges.get(v, t)));
            }
        }
        let ranges: Vec<Option<&BrickRanges>> = state.ranges.iter().map(|r| r.as_ref().map(|(_, b)| b.as_ref())).collect();
        let mut changed = false;
        for c in 0..p.compiled.plan.chains.len() {
            let inputs = chain_inputs(&p.compiled.plan, g, c, &state.ranges, rows);
            if state.chains[c].as_ref().is_some_and(|(held, _)| *held == inputs) {
                continue;
            }
            let grid = chain_grid(&p.compiled.plan, g, reg, c, &ranges, rows).map_err(RenderError::Graph)?;
            state.chains[c] = Some((inputs, grid));
            state.grid_computes += 1;
            changed = true;
        }
        if changed {
            let grids: Vec<&[u8]> = state.chains.iter().map(|c| c.as_ref().map_or(&[][..], |(_, grid)| grid.as_slice())).collect();
            self.gpu.queue.write_buffer(&state.buffer, 0, bytemuck::cast_slice(&skip_words(&grids)));
        }
        Ok(())
    }
}

/// Everything chain `c`'s grid depends on besides the plan: its classify
/// parameters (window, opacity, tables), the atlas rows of its tables and
/// which brick ranges its volume has.
fn chain_inputs(plan: &Plan, g: &SceneGraph, c: usize, ranges: &[Option<(f32, Arc<BrickRanges>)>], rows: &[Vec<[f32; 4]>]) -> blake3::Hash {
    let c = &plan.chains[c];
    let mut h = blake3::Hasher::new();
    h.update(format!("{:?}", g.node(c.classify).map(|n| &n.params)).as_bytes());
    for l in plan.luts.iter().filter(|l| l.node == c.classify) {
        for row in rows.iter().skip(l.row as usize).take(l.rows as usize) {
            h.update(bytemuck::cast_slice(row));
        }
    }
    let held = ranges[c.volume_slot].as_ref().map(|(_, r)| Arc::as_ptr(r) as usize);
    h.update(format!("{held:?}").as_bytes());
    h.finalize()
}

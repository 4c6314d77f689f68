//! The GPU memory a case needs, known before anything is allocated: per
//! volume slot its texture (the native width `encoding::texels` picks; 4
//! bytes a voxel for 4D, derived and mask slots) and its precomputed
//! gradients where a chain asks for them, plus the transfer-function atlas.
//! `Renderer::prepare` refuses a case whose need is over the renderer's
//! budget (`--gpu-memory`), naming the volumes and sizes and the ways out,
//! before it creates a texture. wgpu has no query for a device's memory, so
//! there is no budget unless one is given.

use super::RenderError;
use crate::compile::Plan;
use crate::encoding::texels::{TexelFormat, format_for};
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::volume::Volume;
use crate::volume::level::{self, Factor};
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::Arc;

/// What one volume slot needs.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct VolumeNeed {
    pub node: u32,
    pub file: String,
    pub voxels: u64,
    pub bytes_per_voxel: u64,
    pub texture_bytes: u64,
    /// Precomputed gradients (half floats), 0 where no chain asks for them.
    pub gradient_bytes: u64,
    /// The shading node whose `gradient = "precomputed"` asks for them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gradient_node: Option<u32>,
}

/// What a case needs in all.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct MemoryNeed {
    pub volumes: Vec<VolumeNeed>,
    /// The transfer-function atlas.
    pub table_bytes: u64,
    pub total_bytes: u64,
}

/// Bytes a voxel of precomputed gradients takes (`resources::GRADIENT_FORMAT`).
pub const GRADIENT_BYTES_PER_VOXEL: u64 = 8;

/// The need of `plan` over `volumes` (one per slot, as prepared: derived
/// and mask slots already replaced); `r16`: the device has `R16Unorm`.
pub fn estimate(plan: &Plan, g: &SceneGraph, reg: &Registry, volumes: &[Arc<Volume>], r16: bool) -> Result<MemoryNeed, RenderError> {
    estimate_at(plan, g, reg, volumes, r16, &|_| level::FULL)
}

/// The need with each slot's volume drawn at `factor_of(volume)`.
fn estimate_at(
    plan: &Plan,
    g: &SceneGraph,
    reg: &Registry,
    volumes: &[Arc<Volume>],
    r16: bool,
    factor_of: &dyn Fn(&Volume) -> Factor,
) -> Result<MemoryNeed, RenderError> {
    let wanted = super::resources::precomputed_wanted(plan, g, reg)?;
    let mut needs = Vec::new();
    for (k, (slot, v)) in plan.volumes.iter().zip(volumes).enumerate() {
        let voxels = level::dims_at(v.dims, factor_of(v)).iter().map(|d| *d as u64).product::<u64>();
        // A derived or mask slot, or a 4D volume, holds real values.
        let format = if slot.derived.is_some() || v.frames > 1 { TexelFormat::R32Float } else { format_for(v, r16) };
        let bytes_per_voxel = format.bytes_per_texel() as u64;
        let gradient_node = wanted[k].then(|| plan.chains.iter().find(|c| c.volume_slot == k).and_then(|c| c.gradient_mode)).flatten();
        needs.push(VolumeNeed {
            node: slot.node,
            file: slot.file.clone(),
            voxels,
            bytes_per_voxel,
            texture_bytes: voxels * bytes_per_voxel,
            gradient_bytes: if wanted[k] { voxels * GRADIENT_BYTES_PER_VOXEL } else { 0 },
            gradient_node,
        });
    }
    let table_bytes = u64::from(plan.lut_atlas_rows()) * crate::encoding::LUT_WIDTH as u64 * 16;
    let total_bytes = needs.iter().map(|n| n.texture_bytes + n.gradient_bytes).sum::<u64>() + table_bytes;
    Ok(MemoryNeed { volumes: needs, table_bytes, total_bytes })
}

/// How many times a volume may be halved to fit (32× coarser per axis at most).
pub const MAX_HALVINGS: u32 = 5;

/// The level a volume file is drawn at, and why it is not the full one.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Level {
    pub factor: Factor,
    /// The sentence a user sees (render's stderr, over the viewer's 3D
    /// view, `bench`, Python's warning); `None` at the full level.
    pub notice: Option<String>,
}

/// Per volume file of `volumes` (the slots' full-resolution sources, keyed
/// by `Volume::source`), the level that makes every axis fit `max_dim`
/// texels and then the case fit `budget`: the volume taking the most memory
/// is halved first, again and again, at most [`MAX_HALVINGS`] times. A case
/// that does not fit even so is refused, as before, naming what it needs.
pub fn choose_levels(
    plan: &Plan,
    g: &SceneGraph,
    reg: &Registry,
    volumes: &[Arc<Volume>],
    r16: bool,
    budget: Option<u64>,
    max_dim: usize,
) -> Result<BTreeMap<PathBuf, Level>, RenderError> {
    // One full volume per file (slots of one file share it).
    let files: BTreeMap<&PathBuf, &Volume> = volumes.iter().map(|v| (&v.source, v.as_ref())).collect();
    let mut factors: BTreeMap<PathBuf, Factor> = files.keys().map(|p| ((*p).clone(), level::FULL)).collect();
    let mut limited = BTreeSet::new();
    for (path, v) in &files {
        let f = factors.get_mut(*path).expect("every file has a factor");
        for (d, x) in v.dims.iter().zip(f.iter_mut()) {
            while d.div_ceil(*x as usize) > max_dim {
                *x *= 2;
                limited.insert((*path).clone());
            }
        }
    }
    let need_at = |factors: &BTreeMap<PathBuf, Factor>| estimate_at(plan, g, reg, volumes, r16, &|v| factors[&v.source]);
    let full = estimate(plan, g, reg, volumes, r16)?;
    let mut need = need_at(&factors)?;
    let mut budget_halved = BTreeSet::new();
    while let Some(budget) = budget.filter(|b| need.total_bytes > *b) {
        // The file taking the most memory that can still be halved.
        let mut by_file: BTreeMap<&PathBuf, u64> = BTreeMap::new();
        for (n, v) in need.volumes.iter().zip(volumes) {
            *by_file.entry(&v.source).or_default() += n.texture_bytes + n.gradient_bytes;
        }
        let halvable = |p: &PathBuf| {
            let f = factors[p];
            f.iter().map(|x| x.trailing_zeros()).max().unwrap_or(0) < MAX_HALVINGS
                && level::dims_at(files[p].dims, f).iter().any(|d| *d > 1)
        };
        let Some((path, _)) = by_file.into_iter().filter(|(p, _)| halvable(p)).max_by_key(|(p, b)| (*b, std::cmp::Reverse((*p).clone())))
        else {
            return Err(RenderError::OverBudget(over_budget_message(&full, budget)));
        };
        let f = factors.get_mut(path).expect("every file has a factor");
        let dims = level::dims_at(files[path].dims, *f);
        for (x, d) in f.iter_mut().zip(dims) {
            if d > 1 {
                *x *= 2;
            }
        }
        budget_halved.insert(path.clone());
        need = need_at(&factors)?;
    }
    let mut levels = BTreeMap::new();
    for (path, factor) in &factors {
        let v = files[path];
        let nodes: Vec<String> =
            plan.volumes.iter().zip(volumes).filter(|(_, v)| &v.source == path).map(|(s, _)| s.node.to_string()).collect();
        let d = level::dims_at(v.dims, *factor);
        let name = format!(
            "{} ({})",
            if nodes.len() == 1 { format!("node {}", nodes[0]) } else { format!("nodes {}", nodes.join(", ")) },
            path.display()
        );
        let mut why = Vec::new();
        if limited.contains(path) {
            why.push(format!(
                "its {}×{}×{} voxels exceed this GPU's 3D texture limit of {max_dim} per axis",
                v.dims[0], v.dims[1], v.dims[2]
            ));
        }
        if budget_halved.contains(path) {
            why.push(format!(
                "the case needs {} at full resolution, over the GPU memory budget of {} (--gpu-memory; it takes {} now)",
                mb(full.total_bytes),
                mb(budget.unwrap_or(0)),
                mb(need.total_bytes)
            ));
        }
        let notice = (*factor != level::FULL).then(|| {
            format!(
                "{name} is drawn at a coarser level, {} ({}×{}×{} voxels of {}×{}×{}): {}",
                describe_factor(*factor),
                d[0],
                d[1],
                d[2],
                v.dims[0],
                v.dims[1],
                v.dims[2],
                why.join("; ")
            )
        });
        levels.insert(path.clone(), Level { factor: *factor, notice });
    }
    Ok(levels)
}

/// "2× coarser", "2× coarser along x", "4× coarser along x, 2× along z".
pub fn describe_factor(f: Factor) -> String {
    if f[0] == f[1] && f[1] == f[2] {
        return format!("{}× coarser", f[0]);
    }
    let parts: Vec<String> = ["x", "y", "z"].iter().zip(f).filter(|(_, x)| *x > 1).map(|(a, x)| format!("{x}× along {a}")).collect();
    format!("coarser {}", parts.join(", "))
}

/// Megabytes, for messages.
pub fn mb(bytes: u64) -> String {
    format!("{:.1} MB", bytes as f64 / 1e6)
}

/// The refusal of a case over `budget`: every volume's share and the ways out.
pub fn over_budget_message(need: &MemoryNeed, budget: u64) -> String {
    let mut s = format!("this case needs {} of GPU memory, over the budget of {} (--gpu-memory):", mb(need.total_bytes), mb(budget));
    let mut by_size: Vec<&VolumeNeed> = need.volumes.iter().collect();
    by_size.sort_by_key(|n| std::cmp::Reverse(n.texture_bytes + n.gradient_bytes));
    for n in &by_size {
        s.push_str(&format!("\n  node {} ({}): {} voxels × {} B = {}", n.node, n.file, n.voxels, n.bytes_per_voxel, mb(n.texture_bytes)));
        if n.gradient_bytes > 0 {
            s.push_str(&format!(", precomputed gradients {}", mb(n.gradient_bytes)));
        }
    }
    s.push_str(&format!("\n  transfer-function tables: {}", mb(need.table_bytes)));
    s.push_str("\nways out: give a larger --gpu-memory if the GPU has it");
    for n in by_size.iter().filter(|n| n.gradient_bytes > 0) {
        if let Some(shade) = n.gradient_node {
            s.push_str(&format!(
                "; central-difference gradients for node {} (--set {shade}.gradient=central) free {}",
                n.node,
                mb(n.gradient_bytes)
            ));
        }
    }
    s.push_str("; crop or resample the largest volumes");
    s
}

/// Parses a size: bytes, or a number with K, M, G or T (powers of 1024; a
/// trailing B or iB is allowed): `512M`, `1.5G`, `2GiB`.
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let t = t.strip_suffix("iB").or_else(|| t.strip_suffix('B')).unwrap_or(t);
    let (digits, unit) = match t.char_indices().find(|(_, c)| c.is_ascii_alphabetic()) {
        Some((i, _)) => (&t[..i], &t[i..]),
        None => (t, ""),
    };
    let scale: u64 = match unit.to_ascii_uppercase().as_str() {
        "" => 1,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        "T" => 1 << 40,
        other => return Err(format!("`{text}`: unknown unit `{other}` (use K, M, G or T)")),
    };
    let x: f64 = digits.trim().parse().map_err(|_| format!("`{text}` is not a size (e.g. 512M, 2G)"))?;
    if !(x.is_finite() && x > 0.0) {
        return Err(format!("`{text}`: a size must be positive"));
    }
    Ok((x * scale as f64) as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_size("512M"), Ok(512 << 20));
        assert_eq!(parse_size("2G"), Ok(2 << 30));
        assert_eq!(parse_size("2GiB"), Ok(2 << 30));
        assert_eq!(parse_size("1.5G"), Ok(3 << 29));
        assert_eq!(parse_size("1000"), Ok(1000));
        assert!(parse_size("-1G").is_err());
        assert!(parse_size("12Q").is_err());
        assert!(parse_size("lots").is_err());
    }
}

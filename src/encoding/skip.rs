//! Empty-space skipping data: per volume, the value range each brick of
//! [`BRICK`]³ voxels' samples read ([`BrickRanges`], once per volume and
//! time); per chain, which bricks can give a visible sample under its
//! classify's tables ([`Transparency`]) and, for each empty brick, its
//! Chebyshev distance in bricks to the nearest brick that can
//! ([`empty_distance`]); all chains' distances packed into the `skip_grid`
//! storage buffer the ray caster reads ([`skip_words`]). Parameter edits
//! rewrite the buffer, never a pipeline.
//!
//! A sample at voxel position v reads the cell whose lower corner is
//! floor(v) (trilinear, and nearest rounds into the same corners) and, for
//! gradients, one voxel further out; it belongs to brick floor(v / B) (B =
//! [`BRICK`]). The range of brick b therefore covers voxels Bb − 1 … Bb + B + 1
//! on each axis: the cell corners Bb … Bb + B of its samples, plus a voxel of margin on
//! each side, which also covers a sample a rounding error past the brick's
//! faces. The ray caster may jump over the bricks of an empty region only
//! while every chain is empty there, and lands back on its sample grid.

use crate::compile::plan::Plan;
use crate::diag::Diagnostics;
use crate::graph::SceneGraph;
use crate::registry::{NodeKind, Registry};
use crate::value::Typed;
use crate::value::tf::LUT_WIDTH;
use std::collections::BTreeMap;

/// Edge of a brick, in voxels (the shader's `empty_until` walks the same grid).
pub use crate::registry::contract::SKIP_BRICK as BRICK;

/// Bricks along each axis of a volume of `dims` voxels.
pub fn brick_dims(dims: [usize; 3]) -> [usize; 3] {
    dims.map(|d| d.div_ceil(BRICK))
}

/// The value range each brick's samples read, bricks x fastest; `None`
/// where the brick holds a NaN (never skipped).
#[derive(Debug, Clone, PartialEq)]
pub struct BrickRanges {
    pub bricks: [usize; 3],
    pub ranges: Vec<Option<(f32, f32)>>,
}

/// Along one axis: for each of `runs` runs of `n` elements (`read(r, i)`:
/// element i of run r), per brick b the (min, max, any NaN) of elements
/// Bb − 1 … Bb + B + 1 (B = [`BRICK`]); laid out run by run, bricks fastest.
fn reduce_axis(n: usize, runs: usize, read: impl Fn(usize, usize) -> (f32, f32, bool)) -> Vec<(f32, f32, bool)> {
    let nb = n.div_ceil(BRICK);
    let mut out = Vec::with_capacity(runs * nb);
    for r in 0..runs {
        for b in 0..nb {
            let lo = (b * BRICK).saturating_sub(1);
            let hi = (b * BRICK + BRICK + 1).min(n - 1);
            let mut acc = (f32::INFINITY, f32::NEG_INFINITY, false);
            for i in lo..=hi {
                let (mn, mx, nan) = read(r, i);
                acc = (acc.0.min(mn), acc.1.max(mx), acc.2 || nan);
            }
            out.push(acc);
        }
    }
    out
}

impl BrickRanges {
    /// The ranges of a volume's values (x fastest) on a grid of `dims`, as
    /// three separable passes (x, then y, then z), each reading its input
    /// once per brick with its margin.
    pub fn of(values: &[f32], dims: [usize; 3]) -> BrickRanges {
        let [nx, ny, nz] = dims;
        let [bx, by, bz] = brick_dims(dims);
        // Pass x: runs are (y, z) rows; output (bx, ny, nz), x fastest.
        let px = reduce_axis(nx, ny * nz, |r, i| {
            let v = values[i + nx * r];
            (v, v, v.is_nan())
        });
        // Pass y: runs are (bx, z) columns; output (bx, by, nz).
        let py = reduce_axis(ny, bx * nz, |r, j| {
            let (x, z) = (r % bx, r / bx);
            px[x + bx * (j + ny * z)]
        });
        // Reorder so each pass writes x fastest: py is laid out (run, brick) = ((x, z), y).
        let py_at = |x: usize, y: usize, z: usize| py[(x + bx * z) * by + y];
        // Pass z: runs are (bx, by); output in (run, brick) = ((x, y), z).
        let pz = reduce_axis(nz, bx * by, |r, k| {
            let (x, y) = (r % bx, r / bx);
            py_at(x, y, k)
        });
        let mut ranges = Vec::with_capacity(bx * by * bz);
        for z in 0..bz {
            for y in 0..by {
                for x in 0..bx {
                    let (mn, mx, nan) = pz[(x + bx * y) * bz + z];
                    ranges.push((!nan && mn <= mx).then_some((mn, mx)));
                }
            }
        }
        BrickRanges { bricks: [bx, by, bz], ranges }
    }
}

/// Whether every sample whose value lies in a range is transparent for a
/// classify node, from its `[empty_space]` declaration (see
/// [`crate::registry::EmptySpace`]): the window maps the range to texels of
/// each table, and the opacity there times the opacity parameter must be 0.
#[derive(Debug, Clone)]
pub struct Transparency {
    window: (f32, f32),
    /// Per table: for each texel, the first texel at or after it with any
    /// opacity (LUT_WIDTH: none); tables scaled by an opacity of 0 are left out.
    next_opaque: Vec<Vec<usize>>,
}

impl Transparency {
    /// The transparency of classify node `node` (kind `kind`, checked
    /// parameters `params`), whose tables start at atlas rows `rows`
    /// (resource → first row); None when the kind declares no `[empty_space]`.
    pub fn new(
        kind: &NodeKind,
        params: &BTreeMap<String, Typed>,
        rows: &BTreeMap<String, (usize, usize)>,
        atlas: &[Vec<[f32; 4]>],
    ) -> Option<Transparency> {
        let es = kind.empty_space.as_ref()?;
        let f = |name: &str| match params.get(name) {
            Some(Typed::Floats(v)) if v.len() == 1 => Some(v[0]),
            _ => None,
        };
        let window = (f(&es.window.0)?, f(&es.window.1)?);
        let mut next_opaque = Vec::new();
        for (table, opacity) in &es.tables {
            if opacity.as_deref().and_then(f) == Some(0.0) {
                continue; // scaled to nothing: never opaque
            }
            let (first, count) = *rows.get(table)?;
            // The most opaque texel over the table's rows (a 2D table: every gradient row).
            let alpha: Vec<f32> = (0..LUT_WIDTH).map(|i| (first..first + count).map(|r| atlas[r][i][3]).fold(0.0, f32::max)).collect();
            let mut next = vec![LUT_WIDTH; LUT_WIDTH + 1];
            for i in (0..LUT_WIDTH).rev() {
                next[i] = if alpha[i] > 0.0 || alpha[i].is_nan() { i } else { next[i + 1] };
            }
            next_opaque.push(next);
        }
        Some(Transparency { window, next_opaque })
    }

    /// Whether every value in [lo, hi] classifies transparent: every table
    /// must be transparent at the texels a lookup of those values reads. A
    /// value beyond the window's ends (by a margin far above rounding) reads
    /// exactly the end texel; inside the window the lookup blends the two
    /// texels around x·255, and one more texel on each side covers the GPU's
    /// rounding of x.
    pub fn transparent(&self, lo: f32, hi: f32) -> bool {
        let raw = |v: f32| (v - self.window.0) / self.window.1.max(1e-20) + 0.5;
        let last = LUT_WIDTH - 1;
        let (x0, x1) = (raw(lo), raw(hi));
        let (i0, i1) = if x1 < -1e-3 {
            (0, 0)
        } else if x0 > 1.0 + 1e-3 {
            (last, last)
        } else {
            let texel = |x: f32| x.clamp(0.0, 1.0) * last as f32;
            ((texel(x0).floor() as usize).saturating_sub(1), (texel(x1).ceil() as usize + 1).min(last))
        };
        self.next_opaque.iter().all(|next| next[i0] > i1)
    }
}

/// For each brick of a grid of `bricks`, 0 where `occupied`, else its
/// Chebyshev (chessboard) distance in bricks to the nearest occupied brick,
/// capped at 255: every brick within distance − 1 of it is empty. Exact, by
/// the two-pass chamfer transform over the 26 neighbours.
pub fn empty_distance(bricks: [usize; 3], occupied: &[bool]) -> Vec<u8> {
    let [bx, by, bz] = bricks;
    // On a grid padded by one far brick on every side, so that the 26
    // neighbours of every brick exist and the passes need no bounds checks
    // (the viewer recomputes a chain's grid on each table edit).
    let far = u16::MAX;
    let (px, py) = (bx + 2, by + 2);
    let padded = |x: usize, y: usize, z: usize| (x + 1) + px * ((y + 1) + py * (z + 1));
    let mut d = vec![far; px * py * (bz + 2)];
    for z in 0..bz {
        for y in 0..by {
            for x in 0..bx {
                if occupied[x + bx * (y + by * z)] {
                    d[padded(x, y, z)] = 0;
                }
            }
        }
    }
    // The offsets of the 13 neighbours before a brick in raster order (the
    // 13 after are their negations).
    let mut before = Vec::with_capacity(13);
    for dz in -1isize..=0 {
        for dy in -1isize..=1 {
            for dx in -1isize..=1 {
                if (dz, dy, dx) < (0, 0, 0) {
                    before.push(dx + px as isize * (dy + py as isize * dz));
                }
            }
        }
    }
    let relax = |d: &mut [u16], here: usize, sign: isize| {
        let mut best = d[here];
        for o in &before {
            // A far neighbour stays far: saturating.
            best = best.min(d[(here as isize + sign * o) as usize].saturating_add(1));
        }
        d[here] = best;
    };
    for z in 0..bz {
        for y in 0..by {
            let row = padded(0, y, z);
            for here in row..row + bx {
                relax(&mut d, here, 1);
            }
        }
    }
    for z in (0..bz).rev() {
        for y in (0..by).rev() {
            let row = padded(0, y, z);
            for here in (row..row + bx).rev() {
                relax(&mut d, here, -1);
            }
        }
    }
    let mut out = Vec::with_capacity(bx * by * bz);
    for z in 0..bz {
        for y in 0..by {
            let row = padded(0, y, z);
            out.extend(d[row..row + bx].iter().map(|v| (*v).min(255) as u8));
        }
    }
    out
}

/// The `skip_grid` buffer: a header word per chain (the word offset of its
/// grid), then each chain's distances, four bricks to a word (brick i in
/// bits 8·(i mod 4) of word i / 4), bricks x fastest.
pub fn skip_words<G: AsRef<[u8]>>(grids: &[G]) -> Vec<u32> {
    let mut words: Vec<u32> = vec![0; grids.len()];
    for (c, grid) in grids.iter().enumerate() {
        words[c] = words.len() as u32;
        for chunk in grid.as_ref().chunks(4) {
            words.push(chunk.iter().enumerate().map(|(i, b)| (*b as u32) << (8 * i)).sum());
        }
    }
    if words.is_empty() {
        words.push(0); // a storage buffer is never empty
    }
    words
}

/// Chain `c`'s grid of the `skip_grid` buffer ([`skip_words`] packs the
/// chains'), from its volume slot's brick ranges (`None` for slots no chain
/// reads) and the atlas rows: a brick is occupied unless the chain's
/// classify declares `[empty_space]` and is transparent over the brick's
/// range; each brick holds its distance to the nearest occupied one
/// (empty when the slot has no ranges).
pub fn chain_grid(
    plan: &Plan,
    g: &SceneGraph,
    reg: &Registry,
    c: usize,
    ranges: &[Option<&BrickRanges>],
    atlas: &[Vec<[f32; 4]>],
) -> Result<Vec<u8>, Diagnostics> {
    let c = &plan.chains[c];
    let Some(r) = ranges[c.volume_slot] else { return Ok(Vec::new()) };
    let kind = crate::compile::plan::kind_of(g, reg, c.classify);
    let params = super::node_params(g, reg, c.classify).map_err(|d| Diagnostics(vec![d]))?;
    let rows = plan.luts.iter().filter(|l| l.node == c.classify).map(|l| (l.resource.clone(), (l.row as usize, l.rows as usize))).collect();
    let occupied: Vec<bool> = match Transparency::new(kind, &params, &rows, atlas) {
        Some(t) => r.ranges.iter().map(|range| range.is_none_or(|(lo, hi)| !t.transparent(lo, hi))).collect(),
        None => vec![true; r.ranges.len()],
    };
    Ok(empty_distance(r.bricks, &occupied))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brick ranges against brute force over each brick's voxels Bb − 1 … Bb + B + 1
    /// on an odd-sized grid, a NaN brick included.
    #[test]
    fn brick_ranges_equal_brute_force() {
        let dims = [19usize, 9, 17];
        let mut values: Vec<f32> = (0..dims[0] * dims[1] * dims[2]).map(|i| ((i * 7919) % 1000) as f32 * 0.5 - 100.0).collect();
        values[3 + 19 * (2 + 9 * 16)] = f32::NAN; // in the last brick along z, and in the margin of the one before
        let r = BrickRanges::of(&values, dims);
        let nb = dims.map(|d| d.div_ceil(BRICK));
        assert_eq!(r.bricks, nb);
        assert!(r.ranges.iter().any(|b| b.is_none()), "the NaN brick");
        for bz in 0..nb[2] {
            for by in 0..nb[1] {
                for bx in 0..nb[0] {
                    let span = |b: usize, n: usize| (b * BRICK).saturating_sub(1)..=(b * BRICK + BRICK + 1).min(n - 1);
                    let mut vals = Vec::new();
                    for z in span(bz, dims[2]) {
                        for y in span(by, dims[1]) {
                            for x in span(bx, dims[0]) {
                                vals.push(values[x + dims[0] * (y + dims[1] * z)]);
                            }
                        }
                    }
                    let want = (!vals.iter().any(|v| v.is_nan())).then(|| {
                        (vals.iter().copied().fold(f32::INFINITY, f32::min), vals.iter().copied().fold(f32::NEG_INFINITY, f32::max))
                    });
                    assert_eq!(r.ranges[bx + nb[0] * (by + nb[1] * bz)], want, "brick ({bx}, {by}, {bz})");
                }
            }
        }
    }

    /// The chamfer transform equals the brute-force Chebyshev distance.
    #[test]
    fn empty_distance_is_the_chessboard_distance() {
        // Flat and thin grids too: the padded passes must not wrap between rows.
        for bricks in [[9usize, 7, 6], [1, 5, 1], [6, 1, 3], [4, 3, 1], [1, 1, 7]] {
            let n = bricks[0] * bricks[1] * bricks[2];
            let occupied: Vec<bool> = (0..n).map(|i| i % 37 == 5 || i == n / 2).collect();
            let d = empty_distance(bricks, &occupied);
            let at = |i: usize| [i % bricks[0], (i / bricks[0]) % bricks[1], i / (bricks[0] * bricks[1])];
            for (i, got) in d.iter().enumerate() {
                let p = at(i);
                let want = (0..n)
                    .filter(|j| occupied[*j])
                    .map(|j| {
                        let q = at(j);
                        (0..3).map(|a| p[a].abs_diff(q[a])).max().unwrap()
                    })
                    .min()
                    .unwrap();
                assert_eq!(*got as usize, want, "grid {bricks:?}, brick {p:?}");
            }
        }
        assert_eq!(empty_distance([2, 1, 1], &[false, false]), vec![255, 255], "nothing occupied: as far as can be");
    }

    /// A table opaque only over texels 128…255 of a window [0, 100]: value
    /// ranges below its start are transparent, ranges reaching it are not.
    #[test]
    fn transparency_follows_the_window_and_the_table() {
        let mut row = vec![[0.0f32; 4]; LUT_WIDTH];
        for t in row.iter_mut().skip(128) {
            t[3] = 0.5;
        }
        let mut next = vec![LUT_WIDTH; LUT_WIDTH + 1];
        for i in (0..LUT_WIDTH).rev() {
            next[i] = if row[i][3] > 0.0 { i } else { next[i + 1] };
        }
        let t = Transparency { window: (50.0, 100.0), next_opaque: vec![next] };
        // Texel 128 sits at x = 128/255 = 0.502, value 50.2: texel 126 (x = 0.494,
        // value 49.4) and below are transparent with the one-texel margin.
        assert!(t.transparent(-1000.0, 49.0));
        assert!(!t.transparent(-1000.0, 50.0), "texel 127's lookup blends into 128");
        assert!(!t.transparent(60.0, 70.0));
        assert!(!t.transparent(200.0, 300.0), "clamped to the last texel, which is opaque");
        // Below the window every value reads texel 0 alone, even where texel 1 is opaque.
        let mut next = vec![LUT_WIDTH; LUT_WIDTH + 1];
        for i in (0..LUT_WIDTH).rev() {
            next[i] = if i >= 1 { i } else { next[i + 1] };
        }
        let ramp = Transparency { window: (50.0, 100.0), next_opaque: vec![next] };
        assert!(ramp.transparent(-500.0, -0.5), "values below the window read texel 0 only");
        assert!(!ramp.transparent(-500.0, 0.2), "inside the window texel 1 blends in");
        let none = Transparency { window: (50.0, 100.0), next_opaque: vec![] };
        assert!(none.transparent(0.0, 1e9), "no table with opacity: everything transparent");
    }
}

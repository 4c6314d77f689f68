//! Coarser levels of detail of a volume, for cases that do not fit: a GPU
//! memory budget (`--gpu-memory`) or a device's 3D texture size. A level is
//! a per-axis power-of-two factor; each halving of an axis averages pairs of
//! voxels along it (the last voxel of an odd axis pairs with itself, as
//! clamp-to-edge sampling would) and puts the coarse voxel's centre at the
//! pair's centre, so the volume stays where it was in the world and every
//! downstream stage — textures, brick ranges, derived volumes, the CPU
//! reference — sees an ordinary, smaller volume.
//!
//! Label volumes ([`ModalityHint::Label`]) are not averaged: a mean of two
//! labels is a third label. Each coarse voxel takes the first voxel of its
//! block instead (the nearest-neighbour choice the chains make for labels).
//! Averages of integers are rounded to the stored type, so a uint8 volume
//! stays 1 byte a voxel at every level. The coarse volume reports the full
//! volume's value range, so windows and tables normalized to it draw the
//! same colours.

use super::{ModalityHint, ToF64, Volume, Voxels};
use glam::DMat4;

/// A per-axis coarsening: each factor a power of two, `[1, 1, 1]` the full volume.
pub type Factor = [u32; 3];

/// The full level.
pub const FULL: Factor = [1, 1, 1];

/// The grid a volume of `dims` has at `factor`: each axis `⌈d / f⌉`.
pub fn dims_at(dims: [usize; 3], factor: Factor) -> [usize; 3] {
    [0, 1, 2].map(|a| dims[a].div_ceil(factor[a] as usize))
}

/// The factor of one halving of the axes in `halve`.
fn halving(halve: [bool; 3]) -> Factor {
    halve.map(|h| if h { 2 } else { 1 })
}

/// Conversion back from an average to a stored sample type.
trait FromF64: ToF64 {
    fn from_f64(x: f64) -> Self;
}

macro_rules! from_f64_int {
    ($($t:ty),*) => {$(
        impl FromF64 for $t {
            #[inline]
            fn from_f64(x: f64) -> Self { x.round().clamp(<$t>::MIN as f64, <$t>::MAX as f64) as $t }
        }
    )*};
}
from_f64_int!(u8, i8, u16, i16, u32, i32);

impl FromF64 for f32 {
    #[inline]
    fn from_f64(x: f64) -> Self {
        x as f32
    }
}

impl FromF64 for f64 {
    #[inline]
    fn from_f64(x: f64) -> Self {
        x
    }
}

/// `src` (`frames` frames of `dims`) with the axes in `halve` halved: pairs
/// averaged (NaN samples left out of a mean unless all are NaN), or with
/// `pick`, each block's first sample kept.
fn halve_samples<T: FromF64>(src: &[T], dims: [usize; 3], frames: usize, halve: [bool; 3], pick: bool) -> Vec<T> {
    let [nx, ny, nz] = dims;
    let [ox, oy, oz] = dims_at(dims, halving(halve));
    let pair = |a: usize, i: usize| -> [usize; 2] { if halve[a] { [2 * i, (2 * i + 1).min(dims[a] - 1)] } else { [i, i] } };
    let mut out = Vec::with_capacity(ox * oy * oz * frames);
    for t in 0..frames {
        let frame = &src[t * nx * ny * nz..(t + 1) * nx * ny * nz];
        for k in 0..oz {
            let zs = pair(2, k);
            for j in 0..oy {
                let ys = pair(1, j);
                for i in 0..ox {
                    let xs = pair(0, i);
                    if pick {
                        out.push(frame[xs[0] + nx * (ys[0] + ny * zs[0])]);
                        continue;
                    }
                    let (mut sum, mut n) = (0.0f64, 0u32);
                    for z in zs {
                        for y in ys {
                            for x in xs {
                                let s = frame[x + nx * (y + ny * z)];
                                if !s.is_nan() {
                                    sum += s.to_f64();
                                    n += 1;
                                }
                            }
                        }
                    }
                    out.push(T::from_f64(if n == 0 { f64::NAN } else { sum / f64::from(n) }));
                }
            }
        }
    }
    out
}

impl Volume {
    /// This volume with the axes in `halve` halved (an axis of one voxel
    /// stays as it is). See the module docs for how values and placement
    /// are kept.
    pub fn halved(&self, halve: [bool; 3]) -> Volume {
        let halve = [0, 1, 2].map(|a| halve[a] && self.dims[a] > 1);
        let pick = self.kind_hint == ModalityHint::Label;
        let (dims, frames) = (self.dims, self.frames);
        let voxels = match &self.voxels {
            Voxels::U8(v) => Voxels::U8(halve_samples(v, dims, frames, halve, pick)),
            Voxels::I8(v) => Voxels::I8(halve_samples(v, dims, frames, halve, pick)),
            Voxels::U16(v) => Voxels::U16(halve_samples(v, dims, frames, halve, pick)),
            Voxels::I16(v) => Voxels::I16(halve_samples(v, dims, frames, halve, pick)),
            Voxels::U32(v) => Voxels::U32(halve_samples(v, dims, frames, halve, pick)),
            Voxels::I32(v) => Voxels::I32(halve_samples(v, dims, frames, halve, pick)),
            Voxels::F32(v) => Voxels::F32(halve_samples(v, dims, frames, halve, pick)),
            Voxels::F64(v) => Voxels::F64(halve_samples(v, dims, frames, halve, pick)),
        };
        // Coarse index I sits at fine index 2I + ½ along a halved axis (the
        // centre of the pair it averages); a picked label sits on its voxel.
        let mut to_fine = DMat4::IDENTITY;
        for (a, _) in halve.iter().enumerate().filter(|(_, h)| **h) {
            to_fine.col_mut(a)[a] = 2.0;
            to_fine.col_mut(3)[a] = if pick { 0.0 } else { 0.5 };
        }
        let range = self.value_range();
        let coarse = Volume {
            source: self.source.clone(),
            dims: dims_at(dims, halving(halve)),
            frames,
            spacing: [0, 1, 2].map(|a| if halve[a] { 2.0 * self.spacing[a] } else { self.spacing[a] }),
            affine: self.affine * to_fine,
            voxels,
            slope: self.slope,
            intercept: self.intercept,
            kind_hint: self.kind_hint,
            notices: self.notices.clone(),
            range_cache: Default::default(),
        };
        let _ = coarse.range_cache.0.set(range);
        coarse
    }

    /// This volume at `factor` (each a power of two): repeated [`Volume::halved`].
    /// The first halving reads `self` (no copy of the full voxels); each
    /// keeps the full value range.
    pub fn at_level(&self, factor: Factor) -> Volume {
        let next = |f: Factor| [0, 1, 2].map(|a| f[a] < factor[a]);
        if factor == FULL {
            return self.clone();
        }
        let mut f = halving(next(FULL));
        let mut v = self.halved(next(FULL));
        while f != factor {
            let halve = next(f);
            v = v.halved(halve);
            f = [0, 1, 2].map(|a| f[a] * halving(halve)[a]);
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec4;
    use std::path::PathBuf;

    /// World position of voxel index `i` of `v`.
    fn world_of(v: &Volume, i: [f64; 3]) -> glam::DVec3 {
        (v.affine * DVec4::new(i[0], i[1], i[2], 1.0)).truncate()
    }

    fn volume(dims: [usize; 3], voxels: Voxels, hint: ModalityHint) -> Volume {
        let mut affine = DMat4::from_scale(glam::DVec3::new(0.5, 1.0, 2.0));
        affine.col_mut(3)[0] = 10.0;
        Volume {
            source: PathBuf::from("v.nii"),
            dims,
            frames: voxels.len() / (dims[0] * dims[1] * dims[2]),
            spacing: [0.5, 1.0, 2.0],
            affine,
            voxels,
            slope: 1.0,
            intercept: 0.0,
            kind_hint: hint,
            notices: Vec::new(),
            range_cache: Default::default(),
        }
    }

    #[test]
    fn halving_averages_pairs_and_keeps_the_world_place() {
        // 3×2×1: x = 0..3 along a row, rows 0 and 1 differ by 10.
        let v = volume([3, 2, 1], Voxels::F32(vec![0.0, 2.0, 4.0, 10.0, 12.0, 14.0]), ModalityHint::Unknown);
        let c = v.halved([true, true, true]);
        assert_eq!(c.dims, [2, 1, 1]);
        // (0+2+10+12)/4 = 6; the odd last column pairs with itself: (4+4+14+14)/4 = 9.
        assert_eq!(c.voxels, Voxels::F32(vec![6.0, 9.0]));
        assert_eq!(c.spacing, [1.0, 2.0, 2.0]);
        // Coarse voxel 0 is the centre of fine voxels 0 and 1 (x) and rows 0 and 1 (y); z untouched.
        assert_eq!(world_of(&c, [0.0, 0.0, 0.0]), (world_of(&v, [0.0, 0.0, 0.0]) + world_of(&v, [1.0, 1.0, 0.0])) / 2.0);
        assert_eq!(world_of(&c, [1.0, 0.0, 0.0]), world_of(&v, [2.5, 0.5, 0.0]));
        // The full range is kept, not the coarse one (6..9).
        assert_eq!(c.value_range(), (0.0, 14.0));
    }

    #[test]
    fn integers_round_to_their_type_and_labels_are_picked() {
        let ct = volume([2, 1, 1], Voxels::I16(vec![-1000, 41]), ModalityHint::Ct);
        assert_eq!(ct.halved([true, false, false]).voxels, Voxels::I16(vec![-480])); // -479.5 rounds away from zero
        let labels = volume([4, 1, 1], Voxels::U8(vec![3, 5, 7, 7]), ModalityHint::Label);
        let c = labels.halved([true, false, false]);
        assert_eq!(c.voxels, Voxels::U8(vec![3, 7]));
        // A picked label keeps its own voxel's place.
        assert_eq!(world_of(&c, [1.0, 0.0, 0.0]), world_of(&labels, [2.0, 0.0, 0.0]));
    }

    #[test]
    fn nan_stays_out_of_a_mean_and_frames_halve_apart() {
        let v = volume([2, 1, 1], Voxels::F32(vec![f32::NAN, 4.0, 1.0, 3.0]), ModalityHint::Unknown);
        assert_eq!(v.frames, 2);
        assert_eq!(v.halved([true, true, true]).voxels, Voxels::F32(vec![4.0, 2.0]));
    }

    #[test]
    fn levels_compose_per_axis() {
        let n = 9 * 4 * 5;
        let v = volume([9, 4, 5], Voxels::F32((0..n).map(|i| i as f32).collect()), ModalityHint::Unknown);
        let c = v.at_level([4, 1, 2]);
        assert_eq!(c.dims, dims_at(v.dims, [4, 1, 2]));
        assert_eq!(c.dims, [3, 4, 3]);
        assert_eq!(c.spacing, [2.0, 1.0, 4.0]);
        // Coarse x index I averages fine 4I..4I+3: its centre is at fine 4I + 1.5.
        assert!((world_of(&c, [1.0, 2.0, 1.0]) - world_of(&v, [5.5, 2.0, 2.5])).length() < 1e-12);
        // The value there: the mean of a 4×1×2 block of a linear ramp is the ramp at its centre.
        let at = |i: f64, j: f64, k: f64| (i + 9.0 * (j + 4.0 * k)) as f32;
        let Voxels::F32(c_vals) = &c.voxels else { unreachable!() };
        let (i, j, k) = (1, 2, 1);
        assert_eq!(c_vals[i + 3 * (j + 4 * k)], at(5.5, 2.0, 2.5));
        assert_eq!(v.at_level(FULL).voxels, v.voxels);
    }
}

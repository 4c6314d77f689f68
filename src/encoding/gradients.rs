//! Precomputed gradients: central differences at voxel centres, which a
//! chain with `gradient = "precomputed"` samples trilinearly instead of
//! differencing on the fly.

use crate::volume::Volume;

/// Central differences at every voxel centre of frame 0 (voxel-index units,
/// edges clamped as the shader's fetches are), as RGBA with a = 0.
pub fn central_gradients(v: &Volume) -> Vec<[f32; 4]> {
    central_gradients_with(v, |_| {})
}

/// [`central_gradients`], calling `slice_done(k)` after each z slice (for progress).
pub fn central_gradients_with(v: &Volume, slice_done: impl FnMut(usize)) -> Vec<[f32; 4]> {
    gradients_of(&v.frame_f32(0), v.dims, slice_done)
}

/// [`central_gradients`] of the volume at continuous time `t` (see
/// [`Volume::time_f32`]): what a 4D volume's precomputed gradients hold.
pub fn central_gradients_at(v: &Volume, t: f32, slice_done: impl FnMut(usize)) -> Vec<[f32; 4]> {
    gradients_of(&v.time_f32(t), v.dims, slice_done)
}

fn gradients_of(vals: &[f32], dims: [usize; 3], mut slice_done: impl FnMut(usize)) -> Vec<[f32; 4]> {
    let [nx, ny, nz] = dims;
    let at = |i: usize, j: usize, k: usize| vals[i + nx * (j + ny * k)];
    let mut out = Vec::with_capacity(vals.len());
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let d = |a: f32, b: f32| 0.5 * (a - b);
                out.push([
                    d(at((i + 1).min(nx - 1), j, k), at(i.saturating_sub(1), j, k)),
                    d(at(i, (j + 1).min(ny - 1), k), at(i, j.saturating_sub(1), k)),
                    d(at(i, j, (k + 1).min(nz - 1)), at(i, j, k.saturating_sub(1))),
                    0.0,
                ]);
            }
        }
        slice_done(k);
    }
    out
}

//! A volume frame as texture bytes in the narrowest format that holds its
//! stored values exactly: uint8 and int8 as `R8Unorm`, uint16 and int16 as
//! `R16Unorm` (where the device has 16-bit normalized textures), everything
//! else as `R32Float` real values. 1 or 2 bytes per voxel instead of 4.
//!
//! A normalized texel reads back as `u / (2ⁿ − 1)` for the stored integer
//! `u` (signed data is biased by 2ⁿ⁻¹ first, so −32768 stays exact), and the
//! real value is `stored · slope + intercept`. Together that is one affine
//! map `value = texel · decode[0] + decode[1]`, which the shader applies to
//! every value it reads from the texture — after trilinear interpolation,
//! which is linear, so interpolating texels and then decoding equals
//! interpolating real values (the CPU oracle's way) up to f32 rounding. The
//! map travels in `VolumeInfo.range.zw`.

use crate::volume::{Volume, Voxels};

/// The texture format of a volume slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TexelFormat {
    R8Unorm,
    R16Unorm,
    R32Float,
}

impl TexelFormat {
    pub fn bytes_per_texel(self) -> usize {
        match self {
            TexelFormat::R8Unorm => 1,
            TexelFormat::R16Unorm => 2,
            TexelFormat::R32Float => 4,
        }
    }
}

/// One frame's texture bytes (x fastest) and how texels map to real values.
#[derive(Debug, Clone, PartialEq)]
pub struct Texels {
    pub format: TexelFormat,
    pub bytes: Vec<u8>,
    /// `value = texel · decode[0] + decode[1]`.
    pub decode: [f32; 2],
}

/// The identity map of a texture that holds real values (`R32Float`).
pub const REAL_VALUES: [f32; 2] = [1.0, 0.0];

/// Frame `frame` of `v` in its narrowest exact format; `r16` says whether
/// the device has `R16Unorm` (without it 16-bit data is uploaded as real values).
///
/// # Panics
/// If `frame >= v.frames`.
/// The format [`encode`] gives `v`'s frames.
pub fn format_for(v: &Volume, r16: bool) -> TexelFormat {
    match &v.voxels {
        Voxels::U8(_) | Voxels::I8(_) => TexelFormat::R8Unorm,
        Voxels::U16(_) | Voxels::I16(_) if r16 => TexelFormat::R16Unorm,
        _ => TexelFormat::R32Float,
    }
}

pub fn encode(v: &Volume, frame: usize, r16: bool) -> Texels {
    assert!(frame < v.frames, "frame {frame} out of range (volume has {} frames)", v.frames);
    let n = v.voxel_count();
    let range = frame * n..(frame + 1) * n;
    let (slope, intercept) = (v.slope, v.intercept);
    // Biased unsigned integer u with real = (u − bias)·slope + intercept, stored
    // as u / max: decode = (max·slope, intercept − bias·slope).
    let decode = |max: f64, bias: f64| [(max * slope) as f32, (intercept - bias * slope) as f32];
    match &v.voxels {
        Voxels::U8(d) => Texels { format: TexelFormat::R8Unorm, bytes: d[range].to_vec(), decode: decode(255.0, 0.0) },
        Voxels::I8(d) => Texels {
            format: TexelFormat::R8Unorm,
            bytes: d[range].iter().map(|x| (i16::from(*x) + 128) as u8).collect(),
            decode: decode(255.0, 128.0),
        },
        Voxels::U16(d) if r16 => Texels {
            format: TexelFormat::R16Unorm,
            bytes: d[range].iter().flat_map(|x| x.to_le_bytes()).collect(),
            decode: decode(65535.0, 0.0),
        },
        Voxels::I16(d) if r16 => Texels {
            format: TexelFormat::R16Unorm,
            bytes: d[range].iter().flat_map(|x| ((i32::from(*x) + 32768) as u16).to_le_bytes()).collect(),
            decode: decode(65535.0, 32768.0),
        },
        _ => Texels { format: TexelFormat::R32Float, bytes: bytemuck::cast_slice(&v.frame_f32(frame)).to_vec(), decode: REAL_VALUES },
    }
}

/// What a texel holds as a number in [0, 1] (normalized formats) or the
/// real value (`R32Float`): the GPU's view of texel `i`, for tests.
pub fn texel_value(t: &Texels, i: usize) -> f32 {
    match t.format {
        TexelFormat::R8Unorm => f32::from(t.bytes[i]) / 255.0,
        TexelFormat::R16Unorm => f32::from(u16::from_le_bytes([t.bytes[2 * i], t.bytes[2 * i + 1]])) / 65535.0,
        TexelFormat::R32Float => f32::from_le_bytes([t.bytes[4 * i], t.bytes[4 * i + 1], t.bytes[4 * i + 2], t.bytes[4 * i + 3]]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::ModalityHint;

    fn volume(voxels: Voxels, slope: f64, intercept: f64) -> Volume {
        let n = match &voxels {
            Voxels::U8(d) => d.len(),
            Voxels::I8(d) => d.len(),
            Voxels::U16(d) => d.len(),
            Voxels::I16(d) => d.len(),
            Voxels::U32(d) => d.len(),
            Voxels::I32(d) => d.len(),
            Voxels::F32(d) => d.len(),
            Voxels::F64(d) => d.len(),
        };
        Volume {
            source: "test".into(),
            dims: [n, 1, 1],
            frames: 1,
            spacing: [1.0; 3],
            affine: glam::DMat4::IDENTITY,
            voxels,
            slope,
            intercept,
            kind_hint: ModalityHint::Unknown,
            notices: Vec::new(),
            range_cache: Default::default(),
        }
    }

    /// Every stored value, the extremes included, decodes to the real value
    /// `stored · slope + intercept` (computed here in f64, not by the loader)
    /// within f32 rounding of the value's magnitude.
    #[test]
    fn every_native_format_decodes_to_the_real_values() {
        let cases: Vec<(Volume, TexelFormat, Vec<f64>)> = vec![
            (volume(Voxels::U8((0..=255).collect()), 0.5, -3.0), TexelFormat::R8Unorm, (0..=255).map(f64::from).collect()),
            (volume(Voxels::I8((-128..=127).collect()), 2.0, 1.0), TexelFormat::R8Unorm, (-128..=127).map(f64::from).collect()),
            (
                volume(Voxels::U16((0..=65535u32).step_by(257).map(|x| x as u16).collect()), 1.0, 0.0),
                TexelFormat::R16Unorm,
                (0..=65535u32).step_by(257).map(f64::from).collect(),
            ),
            (
                volume(Voxels::I16(vec![-32768, -3024, -1024, -1, 0, 1, 40, 1000, 3071, 32767]), 1.0, -1024.0),
                TexelFormat::R16Unorm,
                vec![-32768.0, -3024.0, -1024.0, -1.0, 0.0, 1.0, 40.0, 1000.0, 3071.0, 32767.0],
            ),
            (volume(Voxels::F32(vec![-1.5, 0.0, 7.25]), 1.0, 0.0), TexelFormat::R32Float, vec![-1.5, 0.0, 7.25]),
        ];
        for (v, format, stored) in cases {
            let t = encode(&v, 0, true);
            assert_eq!(t.format, format);
            assert_eq!(format_for(&v, true), format);
            assert_eq!(t.bytes.len(), stored.len() * format.bytes_per_texel());
            for (i, s) in stored.iter().enumerate() {
                let want = s * v.slope + v.intercept;
                let got = f64::from(texel_value(&t, i) * t.decode[0] + t.decode[1]);
                let tol = 1e-6 * (f64::from(t.decode[0]).abs() + want.abs()).max(1.0);
                assert!((got - want).abs() <= tol, "{format:?} stored {s}: {got} vs {want}");
            }
        }
        // Without 16-bit normalized textures 16-bit data is real values.
        let v = volume(Voxels::I16(vec![-5, 9]), 1.0, 0.0);
        let t = encode(&v, 0, false);
        assert_eq!((t.format, t.decode), (TexelFormat::R32Float, REAL_VALUES));
        assert_eq!(format_for(&v, false), TexelFormat::R32Float);
        assert_eq!(format_for(&v, true), TexelFormat::R16Unorm);
        assert_eq!((texel_value(&t, 0), texel_value(&t, 1)), (-5.0, 9.0));
    }
}

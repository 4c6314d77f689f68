//! Synthetic volumes (phantoms) and a small NIfTI-1 writer: the test
//! scenes, benchmarks and examples build their data here, so every image
//! test has a volume whose content is known in closed form.

use glam::DMat4;
use std::io::Write;
use std::path::Path;

/// A float volume in memory, before it is written.
#[derive(Debug, Clone)]
pub struct Phantom {
    pub dims: [usize; 3],
    /// Voxel index → world mm (RAS).
    pub affine: DMat4,
    /// x fastest.
    pub values: Vec<f32>,
}

impl Phantom {
    /// A volume of `dims` voxels of `spacing` mm with its first voxel at `origin`.
    pub fn new(dims: [usize; 3], spacing: [f64; 3], origin: [f64; 3]) -> Phantom {
        let affine = DMat4::from_cols_array(&[
            spacing[0], 0.0, 0.0, 0.0, 0.0, spacing[1], 0.0, 0.0, 0.0, 0.0, spacing[2], 0.0, origin[0], origin[1], origin[2], 1.0,
        ]);
        Phantom { dims, affine, values: vec![0.0; dims[0] * dims[1] * dims[2]] }
    }

    /// Centred on the world origin.
    pub fn centred(dims: [usize; 3], spacing: [f64; 3]) -> Phantom {
        let origin = [0, 1, 2].map(|a| -(dims[a] as f64 - 1.0) * spacing[a] / 2.0);
        Phantom::new(dims, spacing, origin)
    }

    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Sets every voxel from its world position (mm) and index.
    pub fn fill(&mut self, f: impl Fn(glam::DVec3, [usize; 3]) -> f32) {
        for k in 0..self.dims[2] {
            for j in 0..self.dims[1] {
                for i in 0..self.dims[0] {
                    let w = (self.affine * glam::DVec4::new(i as f64, j as f64, k as f64, 1.0)).truncate();
                    let ix = self.index(i, j, k);
                    self.values[ix] = f(w, [i, j, k]);
                }
            }
        }
    }

    /// Writes a NIfTI-1 single file (`.nii`), float32, with the affine as sform.
    pub fn write_nifti(&self, path: &Path) -> std::io::Result<()> {
        write_synced(path, &self.nifti_bytes(false))
    }

    /// Writes an uncompressed NIfTI-1 of int16 samples (values rounded and
    /// clamped, no scaling): a CT in Hounsfield units as scanners store it.
    pub fn write_nifti_i16(&self, path: &Path) -> std::io::Result<()> {
        let mut bytes = self.nifti_header(4, 16, 1.0);
        bytes.extend(self.values.iter().flat_map(|v| (v.round().clamp(-32768.0, 32767.0) as i16).to_le_bytes()));
        write_synced(path, &bytes)
    }

    /// Writes a gzip-compressed NIfTI-1 (`.nii.gz`) quantized to uint8 with
    /// `scl_slope` = max / 255: small enough to commit as sample data.
    pub fn write_nifti_u8_gz(&self, path: &Path) -> std::io::Result<()> {
        let mut enc = flate2::write::GzEncoder::new(std::fs::File::create(path)?, flate2::Compression::best());
        enc.write_all(&self.nifti_bytes(true))?;
        enc.finish()?.sync_all()
    }

    /// Writes a gzip-compressed NIfTI-1 (`.nii.gz`), float32: for values a
    /// uint8 scale cannot hold (a CT in Hounsfield units, negative in air).
    pub fn write_nifti_gz(&self, path: &Path) -> std::io::Result<()> {
        let mut enc = flate2::write::GzEncoder::new(std::fs::File::create(path)?, flate2::Compression::best());
        enc.write_all(&self.nifti_bytes(false))?;
        enc.finish()?.sync_all()
    }

    /// Writes a gzip-compressed NIfTI-1 (`.nii.gz`) of uint16 voxels (values
    /// rounded and clamped to 0 ..= 65535): label maps (object IDs, atlases).
    pub fn write_nifti_u16_gz(&self, path: &Path) -> std::io::Result<()> {
        let mut h = self.nifti_bytes(false);
        h.truncate(352);
        h[70..72].copy_from_slice(&512i16.to_le_bytes()); // uint16
        h[72..74].copy_from_slice(&16i16.to_le_bytes());
        h.extend(self.values.iter().flat_map(|v| (v.round().clamp(0.0, 65535.0) as u16).to_le_bytes()));
        let mut enc = flate2::write::GzEncoder::new(std::fs::File::create(path)?, flate2::Compression::best());
        enc.write_all(&h)?;
        enc.finish()?.sync_all()
    }

    /// Writes `frames` (same grid; the first one's affine) as one 4D NIfTI-1
    /// file, float32, frame after frame: a time series for tests.
    ///
    /// # Panics
    /// If `frames` is empty or the grids differ.
    pub fn write_nifti_4d(frames: &[Phantom], path: &Path) -> std::io::Result<()> {
        assert!(!frames.is_empty() && frames.iter().all(|f| f.dims == frames[0].dims), "4D frames must share one grid");
        let mut h = frames[0].nifti_header(16, 32, 1.0); // float32
        h[40..42].copy_from_slice(&4i16.to_le_bytes()); // dim[0]: 4D
        h[48..50].copy_from_slice(&(frames.len() as i16).to_le_bytes()); // dim[4]: frames
        h[92..96].copy_from_slice(&1.0f32.to_le_bytes()); // pixdim[4]: one time unit per frame
        for f in frames {
            h.extend(f.values.iter().flat_map(|v| v.to_le_bytes()));
        }
        write_synced(path, &h)
    }

    fn nifti_bytes(&self, as_u8: bool) -> Vec<u8> {
        let max = self.values.iter().fold(0.0f32, |m, v| m.max(*v));
        let slope = if as_u8 && max > 0.0 { max / 255.0 } else { 1.0 };
        let (datatype, bitpix) = if as_u8 { (2, 8) } else { (16, 32) }; // uint8 or float32
        let mut h = self.nifti_header(datatype, bitpix, slope);
        if as_u8 {
            h.extend(self.values.iter().map(|v| (v / slope).round().clamp(0.0, 255.0) as u8));
        } else {
            h.extend(self.values.iter().flat_map(|v| v.to_le_bytes()));
        }
        h
    }

    /// A NIfTI-1 header (and the 4 bytes to the data) for this grid.
    fn nifti_header(&self, datatype: i16, bitpix: i16, slope: f32) -> Vec<u8> {
        let mut h = vec![0u8; 352];
        let put_i16 = |h: &mut Vec<u8>, at: usize, v: i16| h[at..at + 2].copy_from_slice(&v.to_le_bytes());
        let put_f32 = |h: &mut Vec<u8>, at: usize, v: f32| h[at..at + 4].copy_from_slice(&v.to_le_bytes());
        h[0..4].copy_from_slice(&348i32.to_le_bytes());
        put_i16(&mut h, 40, 3);
        for a in 0..3 {
            put_i16(&mut h, 42 + 2 * a, self.dims[a] as i16);
        }
        for a in 3..7 {
            put_i16(&mut h, 42 + 2 * a, 1);
        }
        put_i16(&mut h, 70, datatype);
        put_i16(&mut h, 72, bitpix);
        put_f32(&mut h, 76, 1.0);
        for a in 0..3 {
            put_f32(&mut h, 80 + 4 * a, self.affine.col(a).truncate().length() as f32);
        }
        put_f32(&mut h, 108, 352.0);
        put_f32(&mut h, 112, slope);
        put_i16(&mut h, 254, 1); // sform_code: scanner
        for r in 0..3 {
            for c in 0..4 {
                put_f32(&mut h, 280 + 16 * r + 4 * c, self.affine.col(c)[r] as f32);
            }
        }
        h[344..348].copy_from_slice(b"n+1\0");
        h
    }
}

/// Writes `bytes` to a new file at `path` and waits until they are on disk.
fn write_synced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = std::fs::File::create(path)?;
    f.write_all(bytes)?;
    f.sync_all()
}

/// Distance from `p` to the segment `a`–`b`.
pub fn segment_distance(p: glam::DVec3, a: glam::DVec3, b: glam::DVec3) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
    (p - (a + t * ab)).length()
}

/// A tube phantom: polylines with radii; value 1 inside, a 1 mm soft edge.
pub fn tubes(grid: &Phantom, lines: &[(&[[f64; 3]], f64)]) -> Phantom {
    let mut p = grid.clone();
    p.fill(|w, _| {
        let mut best = 0.0f64;
        for (pts, radius) in lines {
            for seg in pts.windows(2) {
                let d = segment_distance(w, glam::DVec3::from(seg[0]), glam::DVec3::from(seg[1]));
                best = best.max((radius + 0.5 - d).clamp(0.0, 1.0));
            }
        }
        best as f32
    });
    p
}

/// Manssour §3's first volume: a sphere of concentric layers (value rising
/// towards the centre) with a thin square plate inside.
pub fn layered_sphere(n: usize) -> Phantom {
    let mut p = Phantom::centred([n; 3], [1.0; 3]);
    let r = n as f64 * 0.45;
    p.fill(|w, _| {
        let d = w.length();
        if w.z.abs() < 1.0 && w.x.abs() < r * 0.4 && w.y.abs() < r * 0.4 {
            1.0
        } else if d < r {
            (0.25 + 0.5 * (1.0 - d / r)) as f32
        } else {
            0.0
        }
    });
    p
}

/// Manssour §3's second volume: a cube of nested layers.
pub fn layered_cube(n: usize) -> Phantom {
    let mut p = Phantom::centred([n; 3], [1.0; 3]);
    let h = n as f64 * 0.35;
    p.fill(|w, _| {
        let m = w.x.abs().max(w.y.abs()).max(w.z.abs());
        if m < h { (0.3 + 0.6 * (1.0 - m / h)) as f32 } else { 0.0 }
    });
    p
}

/// Which special cases a head phantom carries (each breaks plain skull
/// peeling in the way Beyer §5.2's extensions repair).
#[derive(Debug, Clone, Copy, Default)]
pub struct HeadFeatures {
    /// Skin and bone removed in a 30° cone around +x: no bone in front of
    /// the brain there (the T₁ case).
    pub craniotomy: bool,
    /// Below the brain (in a cone around −z), a second thin bone plate
    /// 3 voxels inside the skull with bright soft tissue between them (the
    /// skull base, the T₂ case).
    pub skull_base: bool,
}

/// A head phantom as a registered CT (Hounsfield units) and MR (0…1) pair
/// on one grid of `n`³ voxels of `spacing` mm, centred on the origin.
/// Radii as fractions of R = 0.45 n·spacing: brain (CT 40, MR 0.6 with
/// ±0.05 "gyri") inside 0.76 R, CSF (CT 10, MR 0.3) to 0.8 R, bone (CT
/// 1500, MR 0.1) to 0.9 R, scalp (CT 30, MR 0.9: fat is bright in T1) to R,
/// air (CT −1000, MR 0) outside.
pub fn head(n: usize, spacing: f64, features: HeadFeatures) -> (Phantom, Phantom) {
    let mut ct = Phantom::centred([n; 3], [spacing; 3]);
    let mut mr = ct.clone();
    let r = 0.45 * n as f64 * spacing;
    // (CT, MR) at a world point.
    let tissue = |w: glam::DVec3| -> (f32, f32) {
        let d = w.length() / r;
        let in_hole = features.craniotomy && w.x > 0.0 && (w.y * w.y + w.z * w.z).sqrt() < w.x * (30f64.to_radians()).tan();
        if d < 0.76 {
            if features.skull_base && w.z < -0.6 * w.length() && d > 0.76 - 3.0 * spacing / r - 0.08 {
                // The inner bone plate of the skull base, then bright tissue out to the skull.
                return if d < 0.76 - 3.0 * spacing / r { (1500.0, 0.1) } else { (60.0, 0.9) };
            }
            let gyri = 0.05 * ((w.x * 0.4).sin() * (w.y * 0.4).sin() * (w.z * 0.4).sin());
            return (40.0, (0.6 + gyri) as f32);
        }
        if in_hole && d >= 0.76 {
            return (-1000.0, 0.0);
        }
        if d < 0.8 {
            (10.0, 0.3)
        } else if d < 0.9 {
            (1500.0, 0.1)
        } else if d < 1.0 {
            (30.0, 0.9)
        } else {
            (-1000.0, 0.0)
        }
    };
    ct.fill(|w, _| tissue(w).0);
    mr.fill(|w, _| tissue(w).1);
    (ct, mr)
}

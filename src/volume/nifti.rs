//! NIfTI-1 and NIfTI-2 reader: `.nii`, `.nii.gz`, and `.hdr`/`.img` pairs.
//!
//! This module owns the NIfTI header parser, the choice of affine
//! (sform → qform → pixdim) and reading the voxel block at `vox_offset`.
//!
//! **Why hand-written, not the `nifti` crate:** nifti-rs parses NIfTI-1 only
//! (its header type requires `sizeof_hdr` 348 and stores `dim` as `u16`), so
//! NIfTI-2 files cannot be read with it, and its `qform_affine` panics on
//! negative `pixdim` or an invalid qfac — exactly the lying headers this
//! loader must turn into errors. The header is a fixed binary layout of a
//! few dozen fields, so parsing it here is small and fully under our control.
//!
//! Rules implemented:
//! * Version and byte order from `sizeof_hdr` (348 → NIfTI-1, 540 → NIfTI-2)
//!   read in either byte order; magic must be `n+1`/`ni1` or `n+2`/`ni2`.
//! * gzip is detected from the first bytes (`1f 8b`), not the name.
//! * `dim[0]` 1..=7; missing dims are 1. Dims 4..=`dim[0]` form the frame
//!   count; at most one of them may exceed 1 (e.g. `dim[0]=5` with a
//!   singleton `dim[4]` is fine). Zero or negative dims are errors.
//! * Datatypes u8, i8, u16, i16, u32, i32, f32, f64; anything else is an
//!   "unsupported datatype N (name)" error.
//! * `scl_slope` 0 or non-finite means no scaling (slope 1, intercept 0);
//!   a non-finite `scl_inter` with a valid slope is taken as 0.
//! * Single files: `vox_offset` below the header size + 4 (352 / 544) is
//!   taken as that minimum; larger offsets (gaps, extensions) are honoured.
//! * Affine: sform when `sform_code > 0`, else qform when `qform_code > 0`
//!   (quaternion formula of the standard with nibabel's handling of a ≈ 0,
//!   qfac = `pixdim[0]`, 0 taken as 1, step sizes |pixdim|, 0 taken as 1), else `diag(pixdim[1..4])` with zero
//!   origin (the standard's "method 1"; nibabel's fallback centres and
//!   flips x instead). A non-finite or singular sform falls back to the
//!   qform, and that to the diagonal.
//! * `xyzt_units` is ignored (treated as mm), as nibabel does.

use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};

use flate2::bufread::MultiGzDecoder;
use glam::{DMat4, DVec4};

use super::raw::{self, DType, ReadFail};
use super::{Files, ModalityHint, Volume, VolumeError, affine_ok, guess_hint, spacing_of};

const NIFTI_INTENT_LABEL: i32 = 1002;

/// True when the bytes start with a plausible NIfTI header size field.
pub(super) fn looks_like_header(b: &[u8]) -> bool {
    if b.len() < 4 {
        return false;
    }
    let a = [b[0], b[1], b[2], b[3]];
    let le = i32::from_le_bytes(a);
    let be = i32::from_be_bytes(a);
    matches!(le, 348 | 540) || matches!(be, 348 | 540)
}

/// Parsed header fields (both versions widened to the NIfTI-2 types).
#[derive(Debug, Clone)]
struct Header {
    big_endian: bool,
    header_size: u64,
    dim: [i64; 8],
    datatype: i32,
    pixdim: [f64; 8],
    vox_offset: f64,
    scl_slope: f64,
    scl_inter: f64,
    qform_code: i32,
    sform_code: i32,
    quatern: [f64; 3],
    qoffset: [f64; 3],
    srow: [[f64; 4]; 3],
    intent_code: i32,
    pair: bool,
    /// Precision of the stored quaternion (3 ε of f32 or f64).
    quat_eps: f64,
}

struct Fields<'a> {
    b: &'a [u8],
    big: bool,
}

impl Fields<'_> {
    fn arr<const N: usize>(&self, off: usize) -> [u8; N] {
        let mut a = [0u8; N];
        a.copy_from_slice(&self.b[off..off + N]);
        a
    }
    fn i16(&self, off: usize) -> i16 {
        let a = self.arr::<2>(off);
        if self.big { i16::from_be_bytes(a) } else { i16::from_le_bytes(a) }
    }
    fn i32(&self, off: usize) -> i32 {
        let a = self.arr::<4>(off);
        if self.big { i32::from_be_bytes(a) } else { i32::from_le_bytes(a) }
    }
    fn i64(&self, off: usize) -> i64 {
        let a = self.arr::<8>(off);
        if self.big { i64::from_be_bytes(a) } else { i64::from_le_bytes(a) }
    }
    fn f32(&self, off: usize) -> f64 {
        let a = self.arr::<4>(off);
        (if self.big { f32::from_be_bytes(a) } else { f32::from_le_bytes(a) }) as f64
    }
    fn f64(&self, off: usize) -> f64 {
        let a = self.arr::<8>(off);
        if self.big { f64::from_be_bytes(a) } else { f64::from_le_bytes(a) }
    }
}

fn bad(path: &Path, detail: impl Into<String>) -> VolumeError {
    VolumeError::BadHeader { path: path.to_path_buf(), detail: detail.into() }
}

fn truncated(path: &Path, detail: impl Into<String>) -> VolumeError {
    VolumeError::Truncated { path: path.to_path_buf(), detail: detail.into() }
}

/// Parse a header from `b` (at least 348 bytes; 540 for NIfTI-2).
fn parse_header(path: &Path, b: &[u8]) -> Result<Header, VolumeError> {
    let a = [b[0], b[1], b[2], b[3]];
    let (size, big) = match (i32::from_le_bytes(a), i32::from_be_bytes(a)) {
        (s @ (348 | 540), _) => (s, false),
        (_, s @ (348 | 540)) => (s, true),
        (le, _) => {
            return Err(bad(path, format!("not a NIfTI file: sizeof_hdr is {le}, expected 348 (NIfTI-1) or 540 (NIfTI-2)")));
        }
    };
    if b.len() < size as usize {
        return Err(truncated(path, format!("file ends after {} bytes, inside the {size}-byte NIfTI header", b.len())));
    }
    let f = Fields { b, big };
    let h = if size == 348 {
        let magic = &b[344..348];
        let pair = match magic {
            b"n+1\0" => false,
            b"ni1\0" => true,
            _ => {
                return Err(bad(path, format!("NIfTI-1 magic is {magic:?}, expected \"n+1\\0\" or \"ni1\\0\"")));
            }
        };
        let mut dim = [0i64; 8];
        for (i, d) in dim.iter_mut().enumerate() {
            *d = f.i16(40 + 2 * i) as i64;
        }
        let mut pixdim = [0f64; 8];
        for (i, p) in pixdim.iter_mut().enumerate() {
            *p = f.f32(76 + 4 * i);
        }
        let mut srow = [[0f64; 4]; 3];
        for (r, row) in srow.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = f.f32(280 + 16 * r + 4 * c);
            }
        }
        Header {
            big_endian: big,
            header_size: 348,
            dim,
            datatype: f.i16(70) as i32,
            pixdim,
            vox_offset: f.f32(108),
            scl_slope: f.f32(112),
            scl_inter: f.f32(116),
            qform_code: f.i16(252) as i32,
            sform_code: f.i16(254) as i32,
            quatern: [f.f32(256), f.f32(260), f.f32(264)],
            qoffset: [f.f32(268), f.f32(272), f.f32(276)],
            srow,
            intent_code: f.i16(68) as i32,
            pair,
            quat_eps: 3.0 * f32::EPSILON as f64,
        }
    } else {
        let magic = &b[4..8];
        let pair = match magic {
            b"n+2\0" => false,
            b"ni2\0" => true,
            _ => {
                return Err(bad(path, format!("NIfTI-2 magic is {magic:?}, expected \"n+2\\0\" or \"ni2\\0\"")));
            }
        };
        let mut dim = [0i64; 8];
        for (i, d) in dim.iter_mut().enumerate() {
            *d = f.i64(16 + 8 * i);
        }
        let mut pixdim = [0f64; 8];
        for (i, p) in pixdim.iter_mut().enumerate() {
            *p = f.f64(104 + 8 * i);
        }
        let mut srow = [[0f64; 4]; 3];
        for (r, row) in srow.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = f.f64(400 + 32 * r + 8 * c);
            }
        }
        Header {
            big_endian: big,
            header_size: 540,
            dim,
            datatype: f.i16(12) as i32,
            pixdim,
            vox_offset: f.i64(168) as f64,
            scl_slope: f.f64(176),
            scl_inter: f.f64(184),
            qform_code: f.i32(344),
            sform_code: f.i32(348),
            quatern: [f.f64(352), f.f64(360), f.f64(368)],
            qoffset: [f.f64(376), f.f64(384), f.f64(392)],
            srow,
            intent_code: f.i32(504),
            pair,
            quat_eps: 3.0 * f64::EPSILON,
        }
    };
    Ok(h)
}

fn datatype_of(path: &Path, code: i32) -> Result<DType, VolumeError> {
    let name = match code {
        2 => return Ok(DType::U8),
        4 => return Ok(DType::I16),
        8 => return Ok(DType::I32),
        16 => return Ok(DType::F32),
        64 => return Ok(DType::F64),
        256 => return Ok(DType::I8),
        512 => return Ok(DType::U16),
        768 => return Ok(DType::U32),
        0 => "unknown",
        1 => "binary",
        32 => "complex64",
        128 => "rgb24",
        1024 => "int64",
        1280 => "uint64",
        1536 => "float128",
        1792 => "complex128",
        2048 => "complex256",
        2304 => "rgba32",
        _ => "not a NIfTI datatype code",
    };
    Err(VolumeError::UnsupportedDatatype {
        path: path.to_path_buf(),
        detail: format!("{code} ({name}); supported: uint8, int8, uint16, int16, uint32, int32, float32, float64"),
    })
}

/// `(dims, frames)` from `dim[]`.
fn shape_of(path: &Path, dim: &[i64; 8]) -> Result<([u64; 3], u64), VolumeError> {
    let nd = dim[0];
    if !(1..=7).contains(&nd) {
        return Err(bad(path, format!("dim[0] = {nd}, must be 1..7")));
    }
    let nd = nd as usize;
    for (i, &d) in dim.iter().enumerate().take(nd + 1).skip(1) {
        if d <= 0 {
            return Err(bad(path, format!("dim[{i}] = {d}: every dimension must be at least 1 (dim = {:?})", &dim[..=nd])));
        }
    }
    let get = |i: usize| if i <= nd { dim[i] as u64 } else { 1 };
    let dims = [get(1), get(2), get(3)];
    let extra: Vec<u64> = (4..=nd).map(get).collect();
    let non_single = extra.iter().filter(|&&d| d > 1).count();
    if non_single > 1 {
        return Err(VolumeError::Unsupported {
            path: path.to_path_buf(),
            detail: format!(
                "{}-dimensional data {:?}: only one non-singleton dimension beyond the 3rd (time) is supported",
                nd,
                &dim[1..=nd]
            ),
        });
    }
    let frames = extra.iter().copied().max().unwrap_or(1).max(1);
    Ok((dims, frames))
}

/// The quaternion affine of the NIfTI standard.
///
/// `a = sqrt(1 - b² - c² - d²)`, taken as 0 when `|1 - b² - c² - d²|` is below
/// 3 ε of the stored precision (f32 for NIfTI-1, f64 for NIfTI-2) or
/// negative; the rotation is built from the normalised quaternion. This is
/// what nibabel does, so affines agree with `img.get_qform()`.
fn qform_affine(h: &Header) -> DMat4 {
    let [b, c, d] = h.quatern;
    let a2 = 1.0 - (b * b + c * c + d * d);
    let a = if a2.abs() < h.quat_eps || a2 < 0.0 { 0.0 } else { a2.sqrt() };
    let nq = a * a + b * b + c * c + d * d;
    let r = if !nq.is_finite() || nq <= 1e-300 {
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    } else {
        let s = 2.0 / nq;
        let (x, y, z) = (b * s, c * s, d * s);
        let (wx, wy, wz) = (a * x, a * y, a * z);
        let (xx, xy, xz) = (b * x, b * y, b * z);
        let (yy, yz, zz) = (c * y, c * z, d * z);
        [[1.0 - (yy + zz), xy - wz, xz + wy], [xy + wz, 1.0 - (xx + zz), yz - wx], [xz - wy, yz + wx, 1.0 - (xx + yy)]]
    };
    let step = |p: f64| {
        let p = p.abs();
        if p > 0.0 && p.is_finite() { p } else { 1.0 }
    };
    let dx = step(h.pixdim[1]);
    let dy = step(h.pixdim[2]);
    let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
    let dz = step(h.pixdim[3]) * qfac;
    DMat4::from_cols(
        DVec4::new(r[0][0] * dx, r[1][0] * dx, r[2][0] * dx, 0.0),
        DVec4::new(r[0][1] * dy, r[1][1] * dy, r[2][1] * dy, 0.0),
        DVec4::new(r[0][2] * dz, r[1][2] * dz, r[2][2] * dz, 0.0),
        DVec4::new(h.qoffset[0], h.qoffset[1], h.qoffset[2], 1.0),
    )
}

fn sform_affine(h: &Header) -> DMat4 {
    let s = &h.srow;
    DMat4::from_cols(
        DVec4::new(s[0][0], s[1][0], s[2][0], 0.0),
        DVec4::new(s[0][1], s[1][1], s[2][1], 0.0),
        DVec4::new(s[0][2], s[1][2], s[2][2], 0.0),
        DVec4::new(s[0][3], s[1][3], s[2][3], 1.0),
    )
}

fn pixdim_affine(h: &Header) -> DMat4 {
    let step = |p: f64| {
        let p = p.abs();
        if p > 0.0 && p.is_finite() { p } else { 1.0 }
    };
    DMat4::from_diagonal(DVec4::new(step(h.pixdim[1]), step(h.pixdim[2]), step(h.pixdim[3]), 1.0))
}

fn choose_affine(h: &Header) -> DMat4 {
    if h.sform_code > 0 {
        let m = sform_affine(h);
        if affine_ok(&m) {
            return m;
        }
    }
    if h.qform_code > 0 {
        let m = qform_affine(h);
        if affine_ok(&m) {
            return m;
        }
    }
    pixdim_affine(h)
}

/// A reader over a file that may be gzip-compressed (sniffed from its bytes).
enum Source<'a> {
    Plain(Box<dyn BufRead + 'a>),
    Gz(Box<MultiGzDecoder<Box<dyn BufRead + 'a>>>),
}

impl Read for Source<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            Source::Plain(r) => r.read(buf),
            Source::Gz(r) => r.read(buf),
        }
    }
}

impl<'a> Source<'a> {
    fn open(files: &'a dyn Files, path: &Path) -> Result<(Source<'a>, u64), VolumeError> {
        let (mut br, len) = files.open(path).map_err(|e| raw::io_err(path, e))?;
        let head = br.fill_buf().map_err(|e| raw::io_err(path, e))?.to_vec();
        let gz = head.len() >= 2 && head[0] == 0x1f && head[1] == 0x8b;
        Ok(if gz { (Source::Gz(Box::new(MultiGzDecoder::new(br))), len) } else { (Source::Plain(br), len) })
    }

    fn is_gz(&self) -> bool {
        matches!(self, Source::Gz(_))
    }

    /// Turn a read error into the right `VolumeError` for this source.
    fn err(&self, path: &Path, e: std::io::Error) -> VolumeError {
        if self.is_gz() { VolumeError::Gzip { path: path.to_path_buf(), detail: e.to_string() } } else { raw::io_err(path, e) }
    }
}

/// Read up to `n` bytes (fewer at end of stream).
fn read_up_to(src: &mut Source<'_>, path: &Path, n: usize) -> Result<Vec<u8>, VolumeError> {
    let mut buf = Vec::with_capacity(n);
    let r = src.by_ref().take(n as u64).read_to_end(&mut buf);
    match r {
        Ok(_) => Ok(buf),
        Err(e) => Err(src.err(path, e)),
    }
}

fn read_header<'a>(files: &'a dyn Files, path: &Path) -> Result<(Header, Source<'a>, u64), VolumeError> {
    let (mut src, file_len) = Source::open(files, path)?;
    let mut b = read_up_to(&mut src, path, 348)?;
    if b.len() < 4 {
        let what = if src.is_gz() { "decompresses to" } else { "is" };
        return Err(truncated(path, format!("file {what} {} bytes; a NIfTI header needs at least 348", b.len())));
    }
    let a = [b[0], b[1], b[2], b[3]];
    if b.len() == 348 && (i32::from_le_bytes(a) == 540 || i32::from_be_bytes(a) == 540) {
        let more = read_up_to(&mut src, path, 540 - 348)?;
        b.extend_from_slice(&more);
    }
    let h = parse_header(path, &b)?;
    Ok((h, src, file_len))
}

/// Find the other file of a `.hdr`/`.img` pair (same stem, same case style).
fn pair_path(files: &dyn Files, path: &Path, want_ext: &str) -> Option<PathBuf> {
    let name = path.file_name()?.to_string_lossy().into_owned();
    let lower = name.to_ascii_lowercase();
    let stem_len = [".hdr", ".img"].iter().find(|e| lower.ends_with(*e)).map(|e| name.len() - e.len())?;
    let stem = &name[..stem_len];
    for ext in [want_ext.to_string(), want_ext.to_ascii_uppercase()] {
        let p = path.with_file_name(format!("{stem}{ext}"));
        if files.is_file(&p) {
            return Some(p);
        }
    }
    Some(path.with_file_name(format!("{stem}{want_ext}")))
}

pub(super) fn load(files: &dyn Files, path: &Path) -> Result<Volume, VolumeError> {
    let lower = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    // For a pair, the header lives in .hdr whichever file was named.
    let header_path =
        if lower.ends_with(".img") { pair_path(files, path, ".hdr").unwrap_or_else(|| path.to_path_buf()) } else { path.to_path_buf() };
    let (h, src, file_len) = read_header(files, &header_path)?;

    let dtype = datatype_of(&header_path, h.datatype)?;
    let (dims, frames) = shape_of(&header_path, &h.dim)?;
    let (count, bytes) = raw::checked_size(&header_path, dims, frames, dtype)?;

    if !h.vox_offset.is_finite() || h.vox_offset < 0.0 || h.vox_offset > 1e15 {
        return Err(bad(&header_path, format!("vox_offset = {} is not a valid offset", h.vox_offset)));
    }
    let (data_path, mut src, data_file_len, offset, consumed) = if h.pair {
        let data_path = if lower.ends_with(".img") {
            path.to_path_buf()
        } else {
            pair_path(files, &header_path, ".img").unwrap_or_else(|| header_path.with_extension("img"))
        };
        drop(src);
        let (s, len) = Source::open(files, &data_path)?;
        (data_path, s, len, h.vox_offset as u64, 0u64)
    } else {
        let min = h.header_size + 4;
        let off = (h.vox_offset as u64).max(min);
        (header_path.clone(), src, file_len, off, h.header_size)
    };

    let shape = format!("{} {}", raw::shape_str(dims, frames), dtype.name());
    let short_msg = |got: u64| {
        format!(
            "header says {shape} ({}) but only {} of voxel data follow vox_offset {offset}",
            raw::human_bytes(bytes),
            raw::human_bytes(got)
        )
    };

    // Check the claimed size against what the file can hold before allocating.
    let prealloc = if src.is_gz() {
        let cap = data_file_len.saturating_mul(raw::DEFLATE_MAX_RATIO);
        if offset.saturating_add(bytes) > cap {
            return Err(truncated(
                &data_path,
                format!(
                    "header says {shape} ({}) at vox_offset {offset}, more than a {} gzip file can hold",
                    raw::human_bytes(bytes),
                    raw::human_bytes(data_file_len)
                ),
            ));
        }
        false
    } else {
        let avail = data_file_len.saturating_sub(offset);
        if avail < bytes {
            return Err(truncated(&data_path, short_msg(avail)));
        }
        true
    };

    // Skip to the voxel data.
    let gap = offset.saturating_sub(consumed);
    let skipped = raw::skip(&mut src, gap).map_err(|e| src.err(&data_path, e))?;
    if skipped < gap {
        return Err(truncated(
            &data_path,
            format!(
                "header says {shape} ({}) at vox_offset {offset}, but the data ends {} bytes in",
                raw::human_bytes(bytes),
                consumed + skipped
            ),
        ));
    }

    let pb = raw::progress(bytes, &data_path);
    let voxels = raw::read_voxels(&mut src, dtype, h.big_endian, count, prealloc, pb.as_ref()).map_err(|e| match e {
        ReadFail::Short(got) => truncated(&data_path, short_msg(got)),
        ReadFail::Io(e) => src.err(&data_path, e),
    })?;
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    if src.is_gz() {
        // Drain a bounded tail so the gzip CRC check runs and catches corruption.
        let mut tail = [0u8; 8192];
        let mut drained = 0usize;
        loop {
            match src.read(&mut tail) {
                Ok(0) => break,
                Ok(n) => {
                    drained += n;
                    if drained > (1 << 24) {
                        break;
                    }
                }
                Err(e) => return Err(src.err(&data_path, e)),
            }
        }
    }

    let (slope, intercept) = if h.scl_slope == 0.0 || !h.scl_slope.is_finite() {
        (1.0, 0.0)
    } else {
        let inter = if h.scl_inter.is_finite() { h.scl_inter } else { 0.0 };
        (h.scl_slope, inter)
    };

    let affine = choose_affine(&h);
    // choose_affine only returns matrices with positive column lengths.
    let spacing = spacing_of(&affine).unwrap_or([1.0; 3]);

    let kind_hint = if h.intent_code == NIFTI_INTENT_LABEL { ModalityHint::Label } else { guess_hint(&voxels, slope, intercept) };

    Ok(Volume {
        source: path.to_path_buf(),
        dims: [dims[0] as usize, dims[1] as usize, dims[2] as usize],
        frames: frames as usize,
        spacing,
        affine,
        voxels,
        slope,
        intercept,
        kind_hint,
        notices: Vec::new(),
        range_cache: Default::default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(quatern: [f64; 3], pixdim: [f64; 4]) -> Header {
        Header {
            big_endian: false,
            header_size: 348,
            dim: [3, 1, 1, 1, 1, 1, 1, 1],
            datatype: 2,
            pixdim: [pixdim[0], pixdim[1], pixdim[2], pixdim[3], 0.0, 0.0, 0.0, 0.0],
            vox_offset: 352.0,
            scl_slope: 0.0,
            scl_inter: 0.0,
            qform_code: 1,
            sform_code: 0,
            quatern,
            qoffset: [1.0, 2.0, 3.0],
            srow: [[0.0; 4]; 3],
            intent_code: 0,
            pair: false,
            quat_eps: 3.0 * f32::EPSILON as f64,
        }
    }

    #[test]
    fn qform_identity_and_qfac() {
        let m = qform_affine(&header([0.0; 3], [-1.0, 2.0, 3.0, 4.0]));
        assert_eq!(m.col(0), DVec4::new(2.0, 0.0, 0.0, 0.0));
        assert_eq!(m.col(1), DVec4::new(0.0, 3.0, 0.0, 0.0));
        assert_eq!(m.col(2), DVec4::new(0.0, 0.0, -4.0, 0.0));
        assert_eq!(m.col(3), DVec4::new(1.0, 2.0, 3.0, 1.0));
        // qfac 0 is taken as 1; zero pixdim as 1.
        let m = qform_affine(&header([0.0; 3], [0.0, 0.0, 1.0, 1.0]));
        assert_eq!(m.col(0).x, 1.0);
        assert_eq!(m.col(2).z, 1.0);
    }

    #[test]
    fn qform_half_turn_about_x() {
        // b = 1: a = 0, 180° about x: y and z flip.
        let m = qform_affine(&header([1.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]));
        assert_eq!(m.col(0).truncate(), glam::DVec3::X);
        assert_eq!(m.col(1).truncate(), -glam::DVec3::Y);
        assert_eq!(m.col(2).truncate(), -glam::DVec3::Z);
    }

    #[test]
    fn shapes() {
        let p = Path::new("s.nii");
        assert_eq!(shape_of(p, &[4, 2, 3, 4, 5, 1, 1, 1]).unwrap(), ([2, 3, 4], 5));
        assert_eq!(shape_of(p, &[2, 2, 3, 0, 0, 0, 0, 0]).unwrap(), ([2, 3, 1], 1));
        assert_eq!(shape_of(p, &[5, 2, 3, 4, 1, 6, 1, 1]).unwrap(), ([2, 3, 4], 6));
        assert!(shape_of(p, &[5, 2, 3, 4, 2, 6, 1, 1]).is_err());
        assert!(shape_of(p, &[8, 2, 3, 4, 1, 1, 1, 1]).is_err());
        assert!(shape_of(p, &[3, 2, 0, 4, 1, 1, 1, 1]).is_err());
    }
}

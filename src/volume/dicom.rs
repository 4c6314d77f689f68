//! DICOM series reader: a folder of single-frame slices, via `dicom-object`.
//!
//! This module owns grouping files into series, ordering slices in space,
//! building the affine, and stacking pixel data.
//!
//! Rules:
//! * Every regular file of the folder (not recursive; hidden files and
//!   `DICOMDIR` skipped) with the `DICM` preamble marker is a candidate;
//!   unreadable or non-image files are skipped. Files are grouped by
//!   SeriesInstanceUID and **the largest series is loaded** (ties: the
//!   smallest UID) — unless a single file was named, then its series is.
//! * Slices are sorted by their position along the slice normal
//!   `n = row × column` (the two ImageOrientationPatient direction cosines).
//!   All slices must share orientation, size, pixel spacing and pixel format.
//!   If the spacing between neighbours varies by more than 1% of the mean
//!   (or two slices share a position) the series is refused with the
//!   spacings found: resampling an irregular stack is not this module's job.
//! * Affine (LPS, then x and y negated into RAS+): column 0 = row cosine ×
//!   PixelSpacing\[1\] (column spacing), column 1 = column cosine ×
//!   PixelSpacing\[0\] (row spacing), column 2 = (last position − first
//!   position)/(N − 1) (so gantry tilt shows up as shear; a single slice uses
//!   `n` × SpacingBetweenSlices or SliceThickness or 1), origin = first
//!   slice's ImagePositionPatient. Oblique orientations stay in the affine.
//! * Values: BitsAllocated 8/16/32 with PixelRepresentation (unsigned/signed)
//!   and BitsStored masking/sign extension; RescaleSlope/RescaleIntercept
//!   become [`Volume::slope`]/[`Volume::intercept`] (HU for CT). If slices
//!   disagree on rescale, values are converted to f32 real values instead.
//! * Transfer syntaxes: implicit/explicit VR little endian, explicit VR big
//!   endian and deflated explicit little endian; compressed pixel data
//!   (JPEG, JPEG-LS, JPEG 2000, RLE...) is refused naming the syntax.
//!   Multi-frame and colour images are refused.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use dicom_core::value::{PrimitiveValue, Value};
use dicom_dictionary_std::tags;
use dicom_object::{DefaultDicomObject, OpenFileOptions, Tag};
use glam::{DMat4, DVec3, DVec4};

use super::raw::{self, DType};
use super::{ModalityHint, Volume, VolumeError, Voxels, affine_ok, spacing_of};

/// Uncompressed transfer syntaxes.
const NATIVE_TS: [&str; 4] = ["1.2.840.10008.1.2", "1.2.840.10008.1.2.1", "1.2.840.10008.1.2.1.99", "1.2.840.10008.1.2.2"];
const BIG_ENDIAN_TS: &str = "1.2.840.10008.1.2.2";

fn ts_name(uid: &str) -> &'static str {
    match uid {
        "1.2.840.10008.1.2.4.50" => "JPEG Baseline (Process 1)",
        "1.2.840.10008.1.2.4.51" => "JPEG Extended (Process 2 & 4)",
        "1.2.840.10008.1.2.4.57" => "JPEG Lossless (Process 14)",
        "1.2.840.10008.1.2.4.70" => "JPEG Lossless SV1",
        "1.2.840.10008.1.2.4.80" => "JPEG-LS Lossless",
        "1.2.840.10008.1.2.4.81" => "JPEG-LS Near-Lossless",
        "1.2.840.10008.1.2.4.90" => "JPEG 2000 Lossless",
        "1.2.840.10008.1.2.4.91" => "JPEG 2000",
        "1.2.840.10008.1.2.4.201" => "HTJ2K Lossless",
        "1.2.840.10008.1.2.4.202" => "HTJ2K Lossless RPCL",
        "1.2.840.10008.1.2.4.203" => "HTJ2K",
        "1.2.840.10008.1.2.5" => "RLE Lossless",
        "1.2.840.10008.1.2.4.100" | "1.2.840.10008.1.2.4.101" => "MPEG-2",
        "1.2.840.10008.1.2.4.102" | "1.2.840.10008.1.2.4.103" => "MPEG-4",
        "1.2.840.10008.1.2.4.110" | "1.2.840.10008.1.2.4.111" => "JPEG XL",
        _ => "unknown transfer syntax",
    }
}

fn dicom_err(path: &Path, detail: impl Into<String>) -> VolumeError {
    VolumeError::Dicom { path: path.to_path_buf(), detail: detail.into() }
}

/// What pass 1 learns about one slice file (no pixel data read).
#[derive(Debug, Clone)]
struct Slice {
    path: PathBuf,
    file_len: u64,
    series: String,
    ts: String,
    modality: String,
    rows: u64,
    cols: u64,
    bits_allocated: u64,
    bits_stored: u64,
    signed: bool,
    samples: u64,
    frames: u64,
    ipp: Option<[f64; 3]>,
    iop: Option<[f64; 6]>,
    pixel_spacing: Option<[f64; 2]>,
    slope: f64,
    intercept: f64,
    thickness: Option<f64>,
    between: Option<f64>,
}

fn get_str(obj: &DefaultDicomObject, tag: Tag) -> Option<String> {
    let e = obj.element_opt(tag).ok()??;
    let s = e.to_str().ok()?;
    let s = s.trim_matches(|c: char| c.is_whitespace() || c == '\0');
    Some(s.to_string())
}

fn get_f64s(obj: &DefaultDicomObject, tag: Tag) -> Option<Vec<f64>> {
    let e = obj.element_opt(tag).ok()??;
    let v = e.to_multi_float64().ok()?;
    v.iter().all(|x| x.is_finite()).then_some(v)
}

fn get_f64(obj: &DefaultDicomObject, tag: Tag) -> Option<f64> {
    get_f64s(obj, tag)?.first().copied()
}

fn get_u64(obj: &DefaultDicomObject, tag: Tag) -> Option<u64> {
    let e = obj.element_opt(tag).ok()??;
    let v: i64 = e.to_int().ok()?;
    u64::try_from(v).ok()
}

/// Read the header of one candidate file; `Err` text says why it is skipped.
fn read_slice(path: &Path) -> Result<Slice, String> {
    let head = raw::read_prefix(path, 132).map_err(|e| e.to_string())?;
    if head.len() < 132 || &head[128..132] != b"DICM" {
        return Err("no DICM marker".into());
    }
    let file_len = std::fs::metadata(path).map_err(|e| e.to_string())?.len();
    let obj = OpenFileOptions::new().read_until(tags::PIXEL_DATA).open_file(path).map_err(|e| format!("{e}"))?;
    let ts = obj.meta().transfer_syntax().trim_matches(|c: char| c.is_whitespace() || c == '\0').to_string();
    let rows = get_u64(&obj, tags::ROWS).ok_or("no Rows (not an image)")?;
    let cols = get_u64(&obj, tags::COLUMNS).ok_or("no Columns (not an image)")?;
    let bits_allocated = get_u64(&obj, tags::BITS_ALLOCATED).ok_or("no BitsAllocated")?;
    let f3 = |t| get_f64s(&obj, t);
    Ok(Slice {
        path: path.to_path_buf(),
        file_len,
        series: get_str(&obj, tags::SERIES_INSTANCE_UID).unwrap_or_default(),
        ts,
        modality: get_str(&obj, tags::MODALITY).unwrap_or_default(),
        rows,
        cols,
        bits_allocated,
        bits_stored: get_u64(&obj, tags::BITS_STORED).unwrap_or(bits_allocated),
        signed: get_u64(&obj, tags::PIXEL_REPRESENTATION) == Some(1),
        samples: get_u64(&obj, tags::SAMPLES_PER_PIXEL).unwrap_or(1),
        frames: get_u64(&obj, tags::NUMBER_OF_FRAMES).unwrap_or(1),
        ipp: f3(tags::IMAGE_POSITION_PATIENT).filter(|v| v.len() == 3).map(|v| [v[0], v[1], v[2]]),
        iop: f3(tags::IMAGE_ORIENTATION_PATIENT).filter(|v| v.len() == 6).map(|v| [v[0], v[1], v[2], v[3], v[4], v[5]]),
        pixel_spacing: f3(tags::PIXEL_SPACING).filter(|v| v.len() == 2).map(|v| [v[0], v[1]]),
        slope: get_f64(&obj, tags::RESCALE_SLOPE).unwrap_or(1.0),
        intercept: get_f64(&obj, tags::RESCALE_INTERCEPT).unwrap_or(0.0),
        thickness: get_f64(&obj, tags::SLICE_THICKNESS),
        between: get_f64(&obj, tags::SPACING_BETWEEN_SLICES),
    })
}

/// Load the series that `file` belongs to, from the file's folder.
pub(super) fn load_file_series(file: &Path) -> Result<Volume, VolumeError> {
    let dir = match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    load_folder(&dir, Some(file))
}

/// Load a DICOM series from `dir`: the series of `wanted` if given, else the largest.
pub(super) fn load_folder(dir: &Path, wanted: Option<&Path>) -> Result<Volume, VolumeError> {
    let entries = std::fs::read_dir(dir).map_err(|e| raw::io_err(dir, e))?;
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| raw::io_err(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || name.eq_ignore_ascii_case("DICOMDIR") {
            continue;
        }
        let p = entry.path();
        if p.is_file() {
            files.push(p);
        }
    }
    files.sort();

    let mut slices = Vec::new();
    let mut skipped = 0usize;
    let mut first_skip: Option<String> = None;
    for f in &files {
        match read_slice(f) {
            Ok(s) => slices.push(s),
            Err(why) => {
                skipped += 1;
                if first_skip.is_none() {
                    let name = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                    first_skip = Some(format!("{name}: {why}"));
                }
            }
        }
    }
    if let Some(w) = wanted
        && !slices.iter().any(|s| same_file(&s.path, w))
    {
        let why = read_slice(w).err().unwrap_or_else(|| "not found in its folder".into());
        return Err(dicom_err(w, format!("not a readable DICOM image: {why}")));
    }
    if slices.is_empty() {
        let mut detail = format!("no DICOM image files found in the folder ({} files looked at", files.len());
        if let Some(s) = first_skip {
            detail.push_str(&format!("; {skipped} skipped, e.g. {s}"));
        }
        detail.push(')');
        return Err(dicom_err(dir, detail));
    }

    let mut series: BTreeMap<String, Vec<Slice>> = BTreeMap::new();
    for s in slices {
        series.entry(s.series.clone()).or_default().push(s);
    }
    let chosen_uid = match wanted {
        Some(w) => series.iter().find(|(_, v)| v.iter().any(|s| same_file(&s.path, w))).map(|(k, _)| k.clone()),
        None => {
            let max = series.values().map(Vec::len).max().unwrap_or(0);
            series.iter().find(|(_, v)| v.len() == max).map(|(k, _)| k.clone())
        }
    };
    let Some(uid) = chosen_uid else {
        return Err(dicom_err(dir, "no series found"));
    };
    let series_slices = series.remove(&uid).unwrap_or_default();
    stack(dir, &uid, series_slices)
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

fn stack(dir: &Path, uid: &str, mut slices: Vec<Slice>) -> Result<Volume, VolumeError> {
    let Some(first) = slices.first().cloned() else {
        return Err(dicom_err(dir, format!("series {uid} has no slices")));
    };
    let label = if uid.is_empty() { "(no SeriesInstanceUID)".to_string() } else { uid.to_string() };

    // Per-file checks.
    for s in &slices {
        if !NATIVE_TS.contains(&s.ts.as_str()) {
            return Err(VolumeError::Unsupported {
                path: s.path.clone(),
                detail: format!(
                    "transfer syntax {} ({}) is compressed or unknown; only uncompressed (native) DICOM is supported",
                    s.ts,
                    ts_name(&s.ts)
                ),
            });
        }
        if s.frames > 1 {
            return Err(VolumeError::Unsupported {
                path: s.path.clone(),
                detail: format!("multi-frame image ({} frames); only single-frame slices are supported", s.frames),
            });
        }
        if s.samples != 1 {
            return Err(VolumeError::Unsupported {
                path: s.path.clone(),
                detail: format!("SamplesPerPixel {} (colour); only greyscale is supported", s.samples),
            });
        }
        if !matches!(s.bits_allocated, 8 | 16 | 32) {
            return Err(VolumeError::UnsupportedDatatype {
                path: s.path.clone(),
                detail: format!("BitsAllocated {} (supported: 8, 16, 32)", s.bits_allocated),
            });
        }
        let same = s.rows == first.rows
            && s.cols == first.cols
            && s.bits_allocated == first.bits_allocated
            && s.bits_stored == first.bits_stored
            && s.signed == first.signed;
        if !same {
            return Err(dicom_err(
                &s.path,
                format!(
                    "slice is {}×{} ({}-bit) but the series' first slice is {}×{} ({}-bit)",
                    s.cols, s.rows, s.bits_allocated, first.cols, first.rows, first.bits_allocated
                ),
            ));
        }
        if s.rows == 0 || s.cols == 0 {
            return Err(dicom_err(&s.path, format!("image is {}×{}", s.cols, s.rows)));
        }
    }

    // Geometry.
    let Some(iop) = first.iop else {
        return Err(dicom_err(&first.path, "no ImageOrientationPatient; cannot place slices in space"));
    };
    let row = DVec3::new(iop[0], iop[1], iop[2]);
    let col = DVec3::new(iop[3], iop[4], iop[5]);
    let orthonormal = (row.length() - 1.0).abs() < 1e-2 && (col.length() - 1.0).abs() < 1e-2 && row.dot(col).abs() < 1e-2;
    if !orthonormal {
        return Err(dicom_err(&first.path, format!("ImageOrientationPatient {iop:?} is not two orthogonal unit vectors")));
    }
    let row = row.normalize();
    let col = col.normalize();
    let normal = row.cross(col).normalize();
    for s in &slices {
        let Some(o) = s.iop else {
            return Err(dicom_err(&s.path, "no ImageOrientationPatient"));
        };
        if o.iter().zip(iop.iter()).any(|(a, b)| (a - b).abs() > 1e-3) {
            return Err(dicom_err(&s.path, format!("orientation {o:?} differs from the series' {iop:?}; cannot stack")));
        }
        if s.ipp.is_none() {
            return Err(dicom_err(&s.path, "no ImagePositionPatient; cannot place slice in space"));
        }
    }
    let pos = |s: &Slice| {
        let p = s.ipp.unwrap_or([0.0; 3]);
        DVec3::new(p[0], p[1], p[2])
    };
    slices.sort_by(|a, b| normal.dot(pos(a)).total_cmp(&normal.dot(pos(b))));
    let dists: Vec<f64> = slices.iter().map(|s| normal.dot(pos(s))).collect();
    let gaps: Vec<f64> = dists.windows(2).map(|w| w[1] - w[0]).collect();
    if !gaps.is_empty() {
        let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
        let list = || {
            let shown: Vec<String> = gaps.iter().take(20).map(|g| format!("{g:.3}")).collect();
            let more = if gaps.len() > 20 { format!(", … ({} gaps)", gaps.len()) } else { String::new() };
            format!("{}{more}", shown.join(", "))
        };
        if gaps.iter().any(|&g| g < 1e-3) {
            return Err(VolumeError::UnevenSpacing {
                path: dir.to_path_buf(),
                detail: format!(
                    "series {label}: {} slices, two or more at the same position (spacings found: {} mm); duplicate or multi-acquisition series cannot be stacked",
                    slices.len(),
                    list()
                ),
            });
        }
        if gaps.iter().any(|&g| (g - mean).abs() > 0.01 * mean) {
            return Err(VolumeError::UnevenSpacing {
                path: dir.to_path_buf(),
                detail: format!(
                    "series {label}: {} slices with spacings {} mm (mean {mean:.3} mm, more than 1% apart); refusing to load an irregular stack",
                    slices.len(),
                    list()
                ),
            });
        }
    }
    let Some(ps) = first.pixel_spacing else {
        return Err(dicom_err(&first.path, "no PixelSpacing"));
    };
    for s in &slices {
        let same = s.pixel_spacing.is_some_and(|p| (p[0] - ps[0]).abs() < 1e-4 && (p[1] - ps[1]).abs() < 1e-4);
        if !same {
            return Err(dicom_err(&s.path, format!("PixelSpacing {:?} differs from the series' {ps:?}", s.pixel_spacing)));
        }
    }
    let n = slices.len();
    let origin = pos(&slices[0]);
    let step_k = if n > 1 {
        (pos(&slices[n - 1]) - origin) / (n - 1) as f64
    } else {
        let t = first.between.or(first.thickness).filter(|t| t.is_finite() && *t > 0.0).unwrap_or(1.0);
        normal * t
    };
    let lps = DMat4::from_cols((row * ps[1]).extend(0.0), (col * ps[0]).extend(0.0), step_k.extend(0.0), origin.extend(1.0));
    let affine = DMat4::from_diagonal(DVec4::new(-1.0, -1.0, 1.0, 1.0)) * lps;
    if !affine_ok(&affine) {
        return Err(dicom_err(dir, format!("degenerate geometry (PixelSpacing {ps:?})")));
    }
    let spacing = spacing_of(&affine).unwrap_or([1.0; 3]);

    // Sizes, checked against the files before allocating.
    let dtype = match (first.bits_allocated, first.signed) {
        (8, false) => DType::U8,
        (8, true) => DType::I8,
        (16, false) => DType::U16,
        (16, true) => DType::I16,
        (32, false) => DType::U32,
        _ => DType::I32,
    };
    let dims = [first.cols, first.rows, n as u64];
    let (total, total_bytes) = raw::checked_size(dir, dims, 1, dtype)?;
    let per_slice = (first.cols * first.rows) as usize;
    let slice_bytes = per_slice as u64 * dtype.size();
    for s in &slices {
        if s.file_len < slice_bytes {
            return Err(VolumeError::Truncated {
                path: s.path.clone(),
                detail: format!(
                    "{}×{} {} slice needs {} of pixel data but the file is {}",
                    first.cols,
                    first.rows,
                    dtype.name(),
                    raw::human_bytes(slice_bytes),
                    raw::human_bytes(s.file_len)
                ),
            });
        }
    }

    // Pass 2: pixel data.
    let pb = raw::progress(total_bytes, dir);
    let mut acc = empty_with_capacity(dtype, total);
    for s in &slices {
        let part = read_pixels(s, dtype, per_slice)?;
        append(&mut acc, part);
        if let Some(pb) = &pb {
            pb.inc(slice_bytes);
        }
    }
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }

    let uniform = slices.iter().all(|s| s.slope == first.slope && s.intercept == first.intercept);
    let (voxels, slope, intercept) = if uniform {
        let slope = if first.slope == 0.0 { 1.0 } else { first.slope };
        (acc, slope, first.intercept)
    } else {
        let mut out = Vec::with_capacity(total);
        for (k, s) in slices.iter().enumerate() {
            let m = if s.slope == 0.0 { 1.0 } else { s.slope };
            for idx in k * per_slice..(k + 1) * per_slice {
                out.push((sample(&acc, idx) * m + s.intercept) as f32);
            }
        }
        (Voxels::F32(out), 1.0, 0.0)
    };

    let kind_hint = match first.modality.to_ascii_uppercase().as_str() {
        "CT" => ModalityHint::Ct,
        "MR" => ModalityHint::Mr,
        "PT" | "NM" => ModalityHint::Pet,
        "SEG" => ModalityHint::Label,
        _ => ModalityHint::Unknown,
    };

    Ok(Volume {
        source: dir.to_path_buf(),
        dims: [dims[0] as usize, dims[1] as usize, n],
        frames: 1,
        spacing,
        affine,
        voxels,
        slope,
        intercept,
        kind_hint,
        notices: Vec::new(),
    })
}

fn empty_with_capacity(dtype: DType, n: usize) -> Voxels {
    match dtype {
        DType::U8 => Voxels::U8(Vec::with_capacity(n)),
        DType::I8 => Voxels::I8(Vec::with_capacity(n)),
        DType::U16 => Voxels::U16(Vec::with_capacity(n)),
        DType::I16 => Voxels::I16(Vec::with_capacity(n)),
        DType::U32 => Voxels::U32(Vec::with_capacity(n)),
        DType::I32 => Voxels::I32(Vec::with_capacity(n)),
        DType::F32 => Voxels::F32(Vec::with_capacity(n)),
        DType::F64 => Voxels::F64(Vec::with_capacity(n)),
    }
}

fn append(acc: &mut Voxels, part: Voxels) {
    match (acc, part) {
        (Voxels::U8(a), Voxels::U8(b)) => a.extend(b),
        (Voxels::I8(a), Voxels::I8(b)) => a.extend(b),
        (Voxels::U16(a), Voxels::U16(b)) => a.extend(b),
        (Voxels::I16(a), Voxels::I16(b)) => a.extend(b),
        (Voxels::U32(a), Voxels::U32(b)) => a.extend(b),
        (Voxels::I32(a), Voxels::I32(b)) => a.extend(b),
        (Voxels::F32(a), Voxels::F32(b)) => a.extend(b),
        (Voxels::F64(a), Voxels::F64(b)) => a.extend(b),
        _ => {} // read_pixels always returns the requested type
    }
}

fn sample(v: &Voxels, i: usize) -> f64 {
    match v {
        Voxels::U8(v) => v[i] as f64,
        Voxels::I8(v) => v[i] as f64,
        Voxels::U16(v) => v[i] as f64,
        Voxels::I16(v) => v[i] as f64,
        Voxels::U32(v) => v[i] as f64,
        Voxels::I32(v) => v[i] as f64,
        Voxels::F32(v) => v[i] as f64,
        Voxels::F64(v) => v[i],
    }
}

/// Read one slice's pixels as `dtype` (already masked / sign-extended).
fn read_pixels(s: &Slice, dtype: DType, count: usize) -> Result<Voxels, VolumeError> {
    let obj = OpenFileOptions::new().open_file(&s.path).map_err(|e| dicom_err(&s.path, format!("cannot read: {e}")))?;
    let elem = obj.element_opt(tags::PIXEL_DATA).ok().flatten().ok_or_else(|| dicom_err(&s.path, "no PixelData element"))?;
    let need = count as u64 * dtype.size();
    let big = s.ts == BIG_ENDIAN_TS;
    // Bytes in little-endian sample order (or big for a big-endian OB value).
    let (bytes, bytes_big): (std::borrow::Cow<'_, [u8]>, bool) = match elem.value() {
        Value::Primitive(PrimitiveValue::U8(b)) => (std::borrow::Cow::Borrowed(&b[..]), big),
        Value::Primitive(PrimitiveValue::U16(v)) => (v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>().into(), false),
        Value::Primitive(PrimitiveValue::I16(v)) => (v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>().into(), false),
        Value::Primitive(PrimitiveValue::U32(v)) => (v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>().into(), false),
        Value::Primitive(PrimitiveValue::I32(v)) => (v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>().into(), false),
        Value::PixelSequence(_) => {
            return Err(VolumeError::Unsupported { path: s.path.clone(), detail: "encapsulated (compressed) pixel data".into() });
        }
        _ => return Err(dicom_err(&s.path, "PixelData has an unexpected value type")),
    };
    if (bytes.len() as u64) < need {
        return Err(VolumeError::Truncated {
            path: s.path.clone(),
            detail: format!(
                "{}×{} {} slice needs {} of pixel data but PixelData holds {}",
                s.cols,
                s.rows,
                dtype.name(),
                raw::human_bytes(need),
                raw::human_bytes(bytes.len() as u64)
            ),
        });
    }
    let mut v = raw::decode_slice(&bytes[..need as usize], dtype, bytes_big, count);
    let bits = s.bits_stored;
    match &mut v {
        Voxels::U16(v) if bits > 0 && bits < 16 => {
            let mask = (1u16 << bits) - 1;
            v.iter_mut().for_each(|x| *x &= mask);
        }
        Voxels::I16(v) if bits > 0 && bits < 16 => {
            let sh = 16 - bits as u32;
            v.iter_mut().for_each(|x| *x = (*x << sh) >> sh);
        }
        Voxels::U8(v) if bits > 0 && bits < 8 => {
            let mask = (1u8 << bits) - 1;
            v.iter_mut().for_each(|x| *x &= mask);
        }
        Voxels::I8(v) if bits > 0 && bits < 8 => {
            let sh = 8 - bits as u32;
            v.iter_mut().for_each(|x| *x = (*x << sh) >> sh);
        }
        _ => {}
    }
    Ok(v)
}

//! DICOM series reader: a folder of single-frame slices, via `dicom-object`.
//!
//! This module owns grouping files into series, ordering slices in space,
//! building the affine, stacking pixel data, and resampling stacks that are
//! not on a regular grid.
//!
//! Rules:
//! * Every regular file of the folder (not recursive; hidden files and
//!   `DICOMDIR` skipped) with the `DICM` preamble marker is a candidate;
//!   unreadable or non-image files are skipped. Files are grouped by
//!   SeriesInstanceUID and **the largest series is loaded** (ties: the
//!   smallest UID) — unless a single file was named, then its series is.
//! * **Refused as inconsistent**, naming why: slices of mixed orientation
//!   (an ImageOrientationPatient value differing from the first slice's by
//!   more than 1e-3, ≈ 0.06°), mixed Rows/Columns/bit depth, mixed
//!   PixelSpacing (more than 1e-4 mm apart), a missing ImageOrientationPatient,
//!   ImagePositionPatient or PixelSpacing.
//! * Slices are sorted by their position `d` along the slice normal
//!   `n = row × column` (the two ImageOrientationPatient direction cosines).
//! * **Position precision.** ImagePositionPatient is decimal text: a value
//!   written with `m` decimals (`-125.3`: m = 1) is off by up to half a unit
//!   of its last digit (0.05 mm); a value whose trailing zeros were dropped
//!   counts with the digits it shows, which only widens the tolerance. Along
//!   a direction `w` a slice's position can thus be off by
//!   `Σ |w_c| · half-unit_c` over its three values; the series' *precision*
//!   along `w` is the largest over its slices. The tolerance along `w` is
//!   that precision, but never below 1e-3 × the mean spacing (1 µm per mm:
//!   values written from single-precision floats carry more digits than they
//!   are accurate to). In-plane (along row and column) it also allows for the
//!   rounding of ImageOrientationPatient: its values' half unit `h` puts the
//!   normal within `2√3·h` rad, so slices may drift `2√3·h` × the stack's
//!   length off it.
//! * **Refused as inconsistent**: two slices closer along `n` than twice the
//!   precision (or 1 µm): duplicates or a second acquisition; and **missing
//!   slices**: a gap between neighbours wider than 1.5 × the median spacing
//!   (the lower median, so that of two gaps the smaller counts). The message
//!   names the gap in mm, its two slices (position order, file,
//!   InstanceNumber) and their positions along `n`. Interpolating across a
//!   missing slice would invent anatomy, so it is not resampled.
//! * **Regular within precision, accepted.** If some line `d_k = a + b·k`
//!   (k the slice's rank) passes within the tolerance of every slice (tested
//!   exactly, by the minimax line fit: least-squares residuals of rounded
//!   positions can exceed the rounding bound by a factor of two or more),
//!   and the in-plane offsets of all slices from the first agree within the
//!   tolerance along row and column (the stack runs along `n`), the spread
//!   is rounding: the grid is the least-squares line through the `d_k`
//!   (step `b·n`, origin at `a` along `n` and at the mean in-plane offset),
//!   and [`Volume::notices`] says so, with the spacings found and the largest
//!   deviation of a slice from the grid. Where every slice lies within
//!   1e-3 × the mean spacing of the line through the first and the last
//!   slice, nothing needs fitting: origin = first slice, step =
//!   (last − first)/(N − 1), no notice (exactly as before fitting existed).
//! * **Resampled** (with a notice naming the series, the reason, the grid and
//!   the largest distance of a slice's ImagePositionPatient from where a
//!   regular stack along the normal from the first slice puts it, in mm):
//!   - a stack *not regular within the precision* (but without missing
//!     slices): N planes from the first slice to the last at the **mean
//!     spacing** (so the grid covers exactly the acquired stack with the
//!     acquired number of slices; the minimum spacing would multiply the
//!     slices to no benefit, as no gap exceeds 1.5 × the median);
//!   - a **gantry-tilted** stack (slice positions not along `n`: in-plane
//!     offsets beyond the tolerance): the grid runs along `n` (at the
//!     least-squares spacing when regular along `n`, so each plane is a
//!     slice), on the first slice's pixel lattice, widened in-plane to cover
//!     every slice's offset footprint. The tilt angle (least-squares offset
//!     per mm along `n`) is in the notice.
//!
//!   Each grid plane interpolates linearly between the two slices around it
//!   (exactly one where it lies on a slice), each sampled bilinearly at the
//!   grid point's position in that slice (exact pixels when not tilted);
//!   nearest neighbour for both when the Modality is SEG. A point only one
//!   of its two slices covers (to half a pixel beyond its outer pixel
//!   centres) takes that slice's value, one neither covers the series'
//!   smallest value (air for CT). Resampled values are f32 real values
//!   (rescale applied, slope 1, intercept 0).
//!
//!   Why resample a tilt rather than keep it as a sheared affine: the ray
//!   caster and the CPU reference sample through the inverse affine and
//!   transform gradients by its transpose, so they would be exact with a
//!   shear; but other code takes [`Volume::spacing`] (the column lengths) as
//!   the steps of orthogonal axes: the crop node's distance transform (mm
//!   distances per axis), the quick-look and viewer pixel aspect and step
//!   sizes; a sheared column is `spacing/cos(tilt)` long, not the slice
//!   spacing. An orthogonal grid is right for all of them; 3D Slicer (when
//!   it hardens its acquisition geometry regularization) and dcm2niix (gantry
//!   tilt correction) resample too.
//! * Affine (LPS, then x and y negated into RAS+): column 0 = row cosine ×
//!   PixelSpacing\[1\] (column spacing), column 1 = column cosine ×
//!   PixelSpacing\[0\] (row spacing), column 2 = the slice step above (a
//!   single slice uses `n` × SpacingBetweenSlices or SliceThickness or 1),
//!   column 3 = the origin. Oblique orientations stay in the affine.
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
    /// Half a unit in the last digit of each ImagePositionPatient value as
    /// stored (see [`ds_half_unit`]); 0 where the text gives no precision.
    ipp_half_unit: [f64; 3],
    /// The largest [`ds_half_unit`] of the ImageOrientationPatient values.
    iop_half_unit: f64,
    instance: Option<i64>,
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

/// Half a unit in the last digit of a decimal string (DS) value: the most a
/// value rounded to that many digits can be off by. `"103.02"` → 0.005,
/// `"-125"` → 0.5, `"1.5E+02"` → 5. `None` if it is not a decimal number.
fn ds_half_unit(s: &str) -> Option<f64> {
    let s = s.trim_matches(|c: char| c.is_whitespace() || c == '\0');
    s.parse::<f64>().ok().filter(|v| v.is_finite())?;
    let (mantissa, exp) = match s.find(['e', 'E']) {
        Some(i) => (&s[..i], s[i + 1..].parse::<i32>().ok()?),
        None => (s, 0),
    };
    let decimals = mantissa.find('.').map_or(0, |i| (mantissa.len() - i - 1) as i32);
    Some(0.5 * 10f64.powi(exp - decimals))
}

/// [`ds_half_unit`] of each value of a decimal-string element; `None` for
/// an absent element or one not all decimal text.
fn ds_precision(obj: &DefaultDicomObject, tag: Tag) -> Option<Vec<f64>> {
    get_str(obj, tag)?.split('\\').map(ds_half_unit).collect()
}

/// [`ds_half_unit`] of each of the three ImagePositionPatient values; zeros
/// when they are not stored as three decimal strings.
fn ipp_precision(obj: &DefaultDicomObject) -> [f64; 3] {
    match ds_precision(obj, tags::IMAGE_POSITION_PATIENT).as_deref() {
        Some(&[a, b, c]) => [a, b, c],
        _ => [0.0; 3],
    }
}

/// Read the header of one candidate file; `Err` text says why it is skipped.
fn read_slice(path: &Path) -> Result<Slice, String> {
    let head = raw::read_prefix(&super::Disk, path, 132).map_err(|e| e.to_string())?;
    if head.len() < 132 || &head[128..132] != b"DICM" {
        return Err("no DICM marker".into());
    }
    let file_len = std::fs::metadata(path).map_err(|e| e.to_string())?.len();
    lengths_fit(path)?;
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
        ipp_half_unit: ipp_precision(&obj),
        iop_half_unit: ds_precision(&obj, tags::IMAGE_ORIENTATION_PATIENT).map_or(0.0, |v| v.into_iter().fold(0.0, f64::max)),
        instance: obj.element_opt(tags::INSTANCE_NUMBER).ok().flatten().and_then(|e| e.to_int::<i64>().ok()),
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

fn file_name(p: &Path) -> String {
    p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| p.display().to_string())
}

/// A slice's ImagePositionPatient (LPS mm; checked present before use).
fn pos(s: &Slice) -> DVec3 {
    let p = s.ipp.unwrap_or([0.0; 3]);
    DVec3::new(p[0], p[1], p[2])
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
                    "mixed image sizes in series {label}: slice is {}×{} ({}-bit) but {} is {}×{} ({}-bit)",
                    s.cols,
                    s.rows,
                    s.bits_allocated,
                    file_name(&first.path),
                    first.cols,
                    first.rows,
                    first.bits_allocated
                ),
            ));
        }
        if s.rows == 0 || s.cols == 0 {
            return Err(dicom_err(&s.path, format!("image is {}×{}", s.cols, s.rows)));
        }
    }

    // Geometry: consistency first (refused), then where the slices lie.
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
        if o.iter().zip(iop.iter()).any(|(a, b)| (a - b).abs() > IOP_TOLERANCE) {
            let angle = |a: DVec3, b: DVec3| a.normalize_or_zero().dot(b).clamp(-1.0, 1.0).acos().to_degrees();
            let (r, c) = (DVec3::new(o[0], o[1], o[2]), DVec3::new(o[3], o[4], o[5]));
            return Err(dicom_err(
                &s.path,
                format!(
                    "mixed orientations in series {label}: ImageOrientationPatient {o:?} differs from {iop:?} (of {}) by {:.3}° (rows) and {:.3}° (columns), more than {IOP_TOLERANCE} per direction cosine; cannot stack",
                    file_name(&first.path),
                    angle(r, row),
                    angle(c, col)
                ),
            ));
        }
        if s.ipp.is_none() {
            return Err(dicom_err(&s.path, "no ImagePositionPatient; cannot place slice in space"));
        }
    }
    let Some(ps) = first.pixel_spacing else {
        return Err(dicom_err(&first.path, "no PixelSpacing"));
    };
    for s in &slices {
        let same = s.pixel_spacing.is_some_and(|p| (p[0] - ps[0]).abs() < 1e-4 && (p[1] - ps[1]).abs() < 1e-4);
        if !same {
            return Err(dicom_err(
                &s.path,
                format!(
                    "mixed pixel spacing in series {label}: PixelSpacing {:?} differs from {ps:?} (of {})",
                    s.pixel_spacing,
                    file_name(&first.path)
                ),
            ));
        }
    }
    let kind_hint = match first.modality.to_ascii_uppercase().as_str() {
        "CT" => ModalityHint::Ct,
        "MR" => ModalityHint::Mr,
        "PT" | "NM" => ModalityHint::Pet,
        "SEG" => ModalityHint::Label,
        _ => ModalityHint::Unknown,
    };

    slices.sort_by(|a, b| normal.dot(pos(a)).total_cmp(&normal.dot(pos(b))));
    let n = slices.len();
    let (origin, step_k, notice, resampling) = if n > 1 {
        let g = place(dir, &label, &slices, [row, col, normal], ps, kind_hint == ModalityHint::Label)?;
        (g.origin, g.step, g.notice, g.resample)
    } else {
        let t = first.between.or(first.thickness).filter(|t| t.is_finite() && *t > 0.0).unwrap_or(1.0);
        (pos(&slices[0]), normal * t, None, None)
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
    let out_dims = match &resampling {
        Some(r) => {
            let d = [r.size[0] as u64, r.size[1] as u64, n as u64];
            raw::checked_size(dir, d, 1, DType::F32)?;
            d
        }
        None => dims,
    };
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
    let (voxels, slope, intercept) = if let Some(r) = &resampling {
        let layout = [first.cols as usize, first.rows as usize];
        (Voxels::F32(resample(&acc, &slices, layout, r)), 1.0, 0.0)
    } else if uniform {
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

    Ok(Volume {
        source: dir.to_path_buf(),
        dims: [out_dims[0] as usize, out_dims[1] as usize, n],
        frames: 1,
        spacing,
        affine,
        voxels,
        slope,
        intercept,
        kind_hint,
        notices: notice.into_iter().collect(),
        range_cache: Default::default(),
    })
}

/// Largest difference of one direction cosine (ImageOrientationPatient
/// value) between slices of one series (≈ 0.06°).
const IOP_TOLERANCE: f64 = 1e-3;

/// A gap between neighbouring slices wider than this many median spacings
/// means slices are missing.
const MISSING_GAP: f64 = 1.5;

/// The position tolerance is never below this fraction of the mean spacing
/// (1 µm per mm): positions written from single-precision floats are off by
/// up to ~1e-7 of their magnitude, whatever digits their text carries.
const SPACING_FLOOR: f64 = 1e-3;

/// Where the voxel grid of a series lies (LPS).
struct Placement {
    /// Position of voxel (0, 0, 0).
    origin: DVec3,
    /// World step per slice index k.
    step: DVec3,
    /// What the user should know about how the slices were placed.
    notice: Option<String>,
    /// Set when the slices must be resampled onto this grid.
    resample: Option<Resample>,
}

/// How to resample a stack onto its [`Placement`] grid.
struct Resample {
    /// Grid size along i and j (k: one plane per slice).
    size: [usize; 2],
    /// Each slice's position along the normal, mm from the first slice.
    depth: Vec<f64>,
    /// Each grid plane's position along the normal, mm from the first slice.
    planes: Vec<f64>,
    /// Per slice: its pixel coordinates (x, y) of grid point (i, j) are
    /// `(i + offset[0], j + offset[1])`.
    offset: Vec<[f64; 2]>,
    /// Nearest neighbour instead of (bi)linear interpolation (labels).
    nearest: bool,
}

/// Places `slices` (two or more, sorted along `axes[2]`, the slice normal;
/// `axes[0]`, `axes[1]` are the row and column directions; `ps` their
/// PixelSpacing) on a regular grid, resampled there if need be (nearest
/// neighbour for `labels`), or refuses them (see the module docs).
fn place(dir: &Path, label: &str, slices: &[Slice], axes: [DVec3; 3], ps: [f64; 2], labels: bool) -> Result<Placement, VolumeError> {
    let [row, col, normal] = axes;
    let n = slices.len();
    let extent = [slices[0].cols, slices[0].rows];
    let p0 = pos(&slices[0]);
    let rel: Vec<DVec3> = slices.iter().map(|s| pos(s) - p0).collect();
    // Along the normal from the first slice, and in-plane offsets from it.
    let depth: Vec<f64> = rel.iter().map(|r| r.dot(normal)).collect();
    let shift: Vec<[f64; 2]> = rel.iter().map(|r| [r.dot(row), r.dot(col)]).collect();
    // How far rounding of the stored decimals can move a position along w.
    let bound = |w: DVec3| slices.iter().map(|s| w.abs().dot(DVec3::from(s.ipp_half_unit))).fold(0.0, f64::max);
    let prec = [bound(row), bound(col), bound(normal)];
    let gaps: Vec<f64> = depth.windows(2).map(|w| w[1] - w[0]).collect();
    let mean = depth[n - 1] / (n - 1) as f64;
    let floor = SPACING_FLOOR * mean;
    let uneven = |detail: String| VolumeError::UnevenSpacing { path: dir.to_path_buf(), detail: format!("series {label}: {detail}") };
    let name = |k: usize| {
        let s = &slices[k];
        let num = s.instance.map(|i| format!(", InstanceNumber {i}")).unwrap_or_default();
        format!("slice {} of {n} ({}{num})", k + 1, file_name(&s.path))
    };
    let at = |k: usize| format!("{:.3} mm", normal.dot(pos(&slices[k])));
    let range = {
        let lo = gaps.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = gaps.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        format!("{lo:.3}–{hi:.3} mm")
    };

    // Two slices in one place: a duplicate or a second acquisition.
    let same = (2.0 * prec[2]).max(1e-3);
    if let Some(k) = gaps.iter().position(|&g| g <= same) {
        return Err(uneven(format!(
            "{} and {} are at the same position ({} along the slice normal, {:.3} mm apart); duplicate or multi-acquisition series cannot be stacked",
            name(k),
            name(k + 1),
            at(k),
            gaps[k]
        )));
    }
    // Missing slices: a gap much wider than the usual spacing (the lower
    // median, so that one wide gap of two still counts).
    let mut sorted = gaps.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[(sorted.len() - 1) / 2];
    if let Some(k) = gaps.iter().position(|&g| g > MISSING_GAP * median) {
        let missing = ((gaps[k] / median).round() as i64 - 1).max(1);
        return Err(uneven(format!(
            "slices missing: a {:.3} mm gap between {} at {} and {} at {} along the slice normal is more than {MISSING_GAP} × the median spacing {median:.3} mm (about {missing} slice(s) missing); refusing to interpolate across it",
            gaps[k],
            name(k),
            at(k),
            name(k + 1),
            at(k + 1)
        )));
    }

    // In-plane, the offsets may also drift by the error of the normal
    // (rounded ImageOrientationPatient text: each cosine within its half
    // unit h, so row and column within √3·h each, their cross product within
    // 2√3·h) times the distance along it.
    let iop_h = slices.iter().map(|s| s.iop_half_unit).fold(0.0, f64::max);
    let digits = {
        let unit = slices.iter().flat_map(|s| s.ipp_half_unit).fold(0.0, f64::max) * 2.0;
        let mut d = Vec::new();
        if unit > 0.0 {
            d.push(format!("ImagePositionPatient to {unit} mm"));
        }
        if iop_h > 0.0 {
            d.push(format!("ImageOrientationPatient to {}", 2.0 * iop_h));
        }
        if d.is_empty() { "values not stored as decimal text".to_string() } else { d.join(", ") }
    };
    let slack = depth[n - 1] * 2.0 * 3f64.sqrt() * iop_h;
    let tol = [prec[0].max(floor) + slack, prec[1].max(floor) + slack, prec[2].max(floor)];
    let within = |dev: f64, tol: f64| dev <= tol * (1.0 + 1e-9);
    let dev_n = minimax_deviation(&depth);
    let regular = within(dev_n, tol[2]);
    let drift = |c: usize| {
        let (lo, hi) = shift.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| (lo.min(s[c]), hi.max(s[c])));
        0.5 * (hi - lo)
    };
    let drift = [drift(0), drift(1)];
    let tilted = !within(drift[0], tol[0]) || !within(drift[1], tol[1]);
    // Within the floor of the line through the first and last slice: as
    // stored (the first slice is the origin), exactly as before fitting was
    // added.
    let negligible =
        depth.iter().enumerate().all(|(k, d)| (d - k as f64 * mean).abs() <= floor) && shift.iter().flatten().all(|s| s.abs() <= floor);
    if negligible {
        return Ok(Placement { origin: p0, step: rel[n - 1] / (n - 1) as f64, notice: None, resample: None });
    }
    let (a, b) = fit_line(&depth);
    let mean_shift = [0, 1].map(|c| shift.iter().map(|s| s[c]).sum::<f64>() / n as f64);
    if regular && !tilted {
        // Regular within the stored precision: the least-squares grid.
        let origin = p0 + normal * a + row * mean_shift[0] + col * mean_shift[1];
        let step = normal * b;
        let worst = slices.iter().enumerate().map(|(k, s)| (pos(s) - (origin + step * k as f64)).length()).fold(0.0, f64::max);
        let notice = format!(
            "series {label}: slice positions deviate up to {worst:.3} mm from a regular grid (spacings {range}), within the rounding of their stored values ({}: tolerance ±{:.3} mm along the slice normal, ±{:.3} mm in-plane); loaded on the least-squares regular grid, spacing {b:.4} mm",
            digits,
            tol[2],
            tol[0].max(tol[1])
        );
        return Ok(Placement { origin, step, notice: Some(notice), resample: None });
    }

    // Resampled. Along the normal: a stack regular within precision keeps
    // its least-squares planes (so output planes are the slices); an uneven
    // one gets N planes at the mean spacing from the first slice to the last.
    let (at_depth, planes, spacing, which) = if regular {
        let fitted: Vec<f64> = (0..n).map(|k| a + b * k as f64).collect();
        (fitted.clone(), fitted, b, "the least-squares spacing")
    } else {
        let mut planes: Vec<f64> = (0..n).map(|k| mean * k as f64).collect();
        planes[n - 1] = depth[n - 1];
        (depth.clone(), planes, mean, "the mean spacing")
    };
    // In-plane: a tilted stack keeps each slice's own offset and the grid
    // spans all of them (on the first slice's pixel lattice); an untilted
    // one has one offset, the mean.
    let shifts: Vec<[f64; 2]> = if tilted { shift.clone() } else { vec![mean_shift; n] };
    let reference = if tilted { [0.0; 2] } else { mean_shift };
    let pixel = [ps[1], ps[0]];
    let mut lo = [0i64; 2];
    let mut size = [0usize; 2];
    for c in 0..2 {
        let (min, max) = shifts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), s| (l.min(s[c]), h.max(s[c])));
        // Lattice points within half a pixel of some slice's outer pixels.
        let first = ((min - reference[c]) / pixel[c] - 0.5 - 1e-6).ceil() as i64;
        let last = ((max - reference[c]) / pixel[c] + extent[c] as f64 - 0.5 + 1e-6).floor() as i64;
        lo[c] = first;
        size[c] = (last - first + 1).max(1) as usize;
    }
    let origin = p0 + row * (reference[0] + lo[0] as f64 * pixel[0]) + col * (reference[1] + lo[1] as f64 * pixel[1]) + normal * planes[0];
    let step = normal * spacing;
    let worst = (0..n)
        .map(|k| {
            let along = depth[k] - planes[k];
            let across = if tilted { shift[k][0].hypot(shift[k][1]) } else { 0.0 };
            along.hypot(across)
        })
        .fold(0.0, f64::max);
    let mut why = Vec::new();
    if tilted {
        // Offset per mm along the normal (least squares): tan(tilt).
        let dbar = depth.iter().sum::<f64>() / n as f64;
        let sdd: f64 = depth.iter().map(|d| (d - dbar).powi(2)).sum();
        let slope = [0, 1].map(|c| depth.iter().zip(&shift).map(|(d, s)| (d - dbar) * (s[c] - mean_shift[c])).sum::<f64>() / sdd);
        let off = shift.iter().map(|s| s[0].hypot(s[1])).fold(0.0, f64::max);
        why.push(format!(
            "gantry tilt ≈ {:.1}° (slices offset up to {off:.3} mm in-plane from the slice normal)",
            slope[0].hypot(slope[1]).atan().to_degrees()
        ));
    }
    if !regular {
        why.push(format!(
            "uneven slice spacing {range}, up to {dev_n:.3} mm off any regular grid, beyond the ±{:.3} mm tolerance along the slice normal (rounding of {digits}; at least 1e-3 × the spacing)",
            tol[2]
        ));
    }
    let notice = format!(
        "series {label}: {}; resampled onto a regular {} × {} × {n} grid along the slice normal with {which} {spacing:.4} mm ({}); largest deviation of a slice from a regular stack along the normal {worst:.3} mm",
        why.join("; "),
        size[0],
        size[1],
        match (labels, tilted) {
            (true, _) => "labels: nearest slice and pixel",
            (false, true) => "linear between neighbouring slices, bilinear within them",
            (false, false) => "linear between neighbouring slices",
        }
    );
    Ok(Placement {
        origin,
        step,
        notice: Some(notice),
        resample: Some(Resample {
            size,
            depth: at_depth,
            planes,
            offset: shifts.iter().map(|s| [0, 1].map(|c| lo[c] as f64 + (reference[c] - s[c]) / pixel[c])).collect(),
            nearest: labels,
        }),
    })
}

/// Least-squares line `y ≈ a + b·k` through `(k, y[k])`, k = 0, 1, …
/// (two or more points). Fitted as a correction to the line through the
/// end points, so points exactly on that line give it back exactly.
fn fit_line(y: &[f64]) -> (f64, f64) {
    let n = y.len();
    let g = (y[n - 1] - y[0]) / (n - 1) as f64;
    let e: Vec<f64> = y.iter().enumerate().map(|(k, v)| v - (y[0] + g * k as f64)).collect();
    let kbar = (n - 1) as f64 / 2.0;
    let ebar = e.iter().sum::<f64>() / n as f64;
    let sxx: f64 = (0..n).map(|k| (k as f64 - kbar).powi(2)).sum();
    let sxy: f64 = e.iter().enumerate().map(|(k, v)| (k as f64 - kbar) * (v - ebar)).sum();
    let slope = sxy / sxx;
    (y[0] + (ebar - slope * kbar), g + slope)
}

/// The smallest possible largest deviation of `(k, y[k])` (k = 0, 1, …) from
/// any straight line (the minimax / Chebyshev line fit): half the narrowest
/// vertical width of their convex hull, which is reached with one side of the
/// strip along a hull edge.
fn minimax_deviation(y: &[f64]) -> f64 {
    if y.len() < 3 {
        return 0.0;
    }
    let pts: Vec<(f64, f64)> = y.iter().enumerate().map(|(k, &v)| (k as f64, v)).collect();
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let hull = |keep_left: bool| {
        let mut h: Vec<(f64, f64)> = Vec::new();
        for &p in &pts {
            while h.len() >= 2 {
                let c = cross(h[h.len() - 2], h[h.len() - 1], p);
                if (keep_left && c <= 0.0) || (!keep_left && c >= 0.0) {
                    h.pop();
                } else {
                    break;
                }
            }
            h.push(p);
        }
        h
    };
    let (lower, upper) = (hull(true), hull(false));
    let width = |edges: &[(f64, f64)], others: &[(f64, f64)], sign: f64| {
        edges
            .windows(2)
            .map(|w| {
                let slope = (w[1].1 - w[0].1) / (w[1].0 - w[0].0);
                others.iter().map(|p| sign * (p.1 - (w[0].1 + slope * (p.0 - w[0].0)))).fold(0.0, f64::max)
            })
            .fold(f64::INFINITY, f64::min)
    };
    0.5 * width(&lower, &upper, 1.0).min(width(&upper, &lower, -1.0))
}

/// The stack `acc` (`slices` of `layout` = cols × rows pixels, x fastest,
/// each with its own rescale) resampled onto the grid `r` describes, as real
/// values: per grid plane, linear interpolation between the two slices around
/// it (or the one it lies on), each sampled bilinearly at the grid point's
/// pixel coordinates (nearest neighbour for both when `r.nearest`, for labels).
/// A grid point that only one of its two slices covers (to half a pixel
/// beyond its outer pixel centres) takes that slice's value; one neither
/// covers takes the smallest value of the series (air for CT).
fn resample(acc: &Voxels, slices: &[Slice], layout: [usize; 2], r: &Resample) -> Vec<f32> {
    let [cols, rows] = layout;
    let nearest = r.nearest;
    let per = cols * rows;
    let n = slices.len();
    let rescale: Vec<(f64, f64)> = slices.iter().map(|s| (if s.slope == 0.0 { 1.0 } else { s.slope }, s.intercept)).collect();
    let real = |k: usize, x: usize, y: usize| {
        let (m, b) = rescale[k];
        sample(acc, k * per + x + cols * y) * m + b
    };
    let fill = (0..n).flat_map(|k| (0..per).map(move |i| (k, i))).map(|(k, i)| real(k, i % cols, i / cols)).fold(f64::INFINITY, f64::min);
    // Pixels `(p0, p1, f)` to blend along one axis at coordinate `x`.
    let taps = |x: f64, m: usize| -> Option<(usize, usize, f64)> {
        if !(x >= -0.5 - 1e-6 && x <= m as f64 - 0.5 + 1e-6) {
            return None;
        }
        let x = x.clamp(0.0, (m - 1) as f64);
        if nearest {
            let p = x.round() as usize;
            return Some((p, p, 0.0));
        }
        let p = x.floor() as usize;
        let f = x - p as f64;
        Some(if f < 1e-6 {
            (p, p, 0.0)
        } else if f > 1.0 - 1e-6 {
            (p + 1, p + 1, 0.0)
        } else {
            (p, p + 1, f)
        })
    };
    let [nx, ny] = r.size;
    let mut out = Vec::with_capacity(nx * ny * r.planes.len());
    let mut below = 0usize;
    for &plane in &r.planes {
        while below + 2 < n && r.depth[below + 1] <= plane {
            below += 1;
        }
        let t = ((plane - r.depth[below]) / (r.depth[below + 1] - r.depth[below])).clamp(0.0, 1.0);
        let mut pair = [(below, 1.0 - t), (below + 1, t)];
        if nearest {
            pair = if t <= 0.5 { [(below, 1.0), (below + 1, 0.0)] } else { [(below, 0.0), (below + 1, 1.0)] };
        }
        // Per contributing slice: its weight and taps along x (per i) and y (per j).
        let used: Vec<_> = pair
            .iter()
            .filter(|(_, w)| *w > 1e-9)
            .map(|&(k, w)| {
                let xs: Vec<_> = (0..nx).map(|i| taps(i as f64 + r.offset[k][0], cols)).collect();
                let ys: Vec<_> = (0..ny).map(|j| taps(j as f64 + r.offset[k][1], rows)).collect();
                (k, w, xs, ys)
            })
            .collect();
        for j in 0..ny {
            for i in 0..nx {
                let (mut sum, mut weight) = (0.0, 0.0);
                for (k, w, xs, ys) in &used {
                    if let (Some((x0, x1, fx)), Some((y0, y1, fy))) = (xs[i], ys[j]) {
                        let line = |y: usize| (1.0 - fx) * real(*k, x0, y) + fx * real(*k, x1, y);
                        sum += w * ((1.0 - fy) * line(y0) + fy * line(y1));
                        weight += w;
                    }
                }
                out.push(if weight > 0.0 { sum / weight } else { fill } as f32);
            }
        }
    }
    out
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

/// Refuses a file whose data elements claim more bytes than the file holds.
/// dicom-parser reserves an element's declared length before reading it,
/// so a 5 kB file claiming a 2.4 GB element (found by the `dicom` fuzz
/// target) would reserve 2.4 GB; here the headers are walked first and the
/// walk stops at the first length the file cannot hold, before its value is
/// read. Files whose preamble or meta table do not read are left to
/// dicom-object, which says what is wrong with them.
fn lengths_fit(path: &Path) -> Result<(), String> {
    use dicom_parser::dataset::DataToken;
    use dicom_transfer_syntax_registry::TransferSyntaxIndex;
    use std::io::Read;
    let file_len = std::fs::metadata(path).map_err(|e| e.to_string())?.len();
    let mut f = std::io::BufReader::new(std::fs::File::open(path).map_err(|e| e.to_string())?);
    // The file meta group (explicit VR little endian, group 0002) first: its
    // reader in dicom-object also allocates declared lengths (found next).
    meta_lengths_fit(path, file_len)?;
    // The preamble; the meta table's reader checks the `DICM` that follows.
    let mut preamble = [0u8; 128];
    if f.read_exact(&mut preamble).is_err() {
        return Ok(());
    }
    let Ok(meta) = dicom_object::meta::FileMetaTable::from_reader(&mut f) else { return Ok(()) };
    let uid = meta.transfer_syntax().trim_end_matches('\0').trim();
    let Some(ts) = dicom_transfer_syntax_registry::TransferSyntaxRegistry.get(uid) else { return Ok(()) };
    let tokens = dicom_parser::DataSetReader::new_with_ts(f, ts).map_err(|e| format!("{e}"))?;
    for token in tokens {
        let (what, len) = match token {
            Ok(DataToken::ElementHeader(h)) => (format!("element {}", h.tag), h.len),
            Ok(DataToken::SequenceStart { tag, len }) => (format!("sequence {tag}"), len),
            Ok(DataToken::ItemStart { len }) => ("a sequence item".to_string(), len),
            Ok(_) => continue,
            // Malformed data: dicom-object says what is wrong when it reads.
            Err(_) => return Ok(()),
        };
        if let Some(n) = len.get()
            && u64::from(n) > file_len
        {
            return Err(format!("{what} claims {} but the file holds {}", raw::human_bytes(n.into()), raw::human_bytes(file_len)));
        }
    }
    Ok(())
}

/// The file meta group's element lengths against the file's size, read as
/// dicom-object reads the group: explicit VR little endian (PS3.10 §7.1), a
/// group length element (0002,0000) first, then elements of any tag until
/// that many bytes are read. A header is a tag, then (except for item tags,
/// group FFFE, which have none) a VR, then a 2-byte length for the VRs of
/// PS3.5 Table 7.1-2 or 2 reserved bytes and a 4-byte length for every other
/// VR, unknown ones included. Only headers are read.
fn meta_lengths_fit(path: &Path, file_len: u64) -> Result<(), String> {
    use std::io::{Read, Seek, SeekFrom};
    const SHORT_LENGTH_VRS: [&[u8; 2]; 21] = [
        b"AE", b"AS", b"AT", b"CS", b"DA", b"DS", b"DT", b"FL", b"FD", b"IS", b"LO", b"LT", b"PN", b"SH", b"SL", b"SS", b"ST", b"TM",
        b"UI", b"UL", b"US",
    ];
    let mut f = std::io::BufReader::new(std::fs::File::open(path).map_err(|e| e.to_string())?);
    // (group, element, value length, header length), or None where the file
    // ends or cannot be read: dicom-object then says what is wrong.
    let header = |f: &mut std::io::BufReader<std::fs::File>| -> Option<(u16, u16, u64, u64)> {
        let mut tag = [0u8; 4];
        f.read_exact(&mut tag).ok()?;
        let group = u16::from_le_bytes([tag[0], tag[1]]);
        let element = u16::from_le_bytes([tag[2], tag[3]]);
        let mut b = [0u8; 4];
        if group == 0xFFFE {
            f.read_exact(&mut b).ok()?;
            return Some((group, element, u64::from(u32::from_le_bytes(b)), 8));
        }
        f.read_exact(&mut b).ok()?;
        if SHORT_LENGTH_VRS.contains(&&[b[0], b[1]]) {
            return Some((group, element, u64::from(u16::from_le_bytes([b[2], b[3]])), 8));
        }
        f.read_exact(&mut b).ok()?;
        Some((group, element, u64::from(u32::from_le_bytes(b)), 12))
    };
    let mut magic = [0u8; 4];
    if f.seek(SeekFrom::Start(128)).is_err() || f.read_exact(&mut magic).is_err() || &magic != b"DICM" {
        return Ok(());
    }
    let Some((0x0002, 0x0000, 4, first)) = header(&mut f) else { return Ok(()) };
    let mut value = [0u8; 4];
    if f.read_exact(&mut value).is_err() {
        return Ok(());
    }
    let group_length = u64::from(u32::from_le_bytes(value));
    let mut at = 132 + first + 4;
    let mut read = 0u64;
    while read < group_length {
        let Some((group, element, len, head)) = header(&mut f) else { return Ok(()) };
        if len == u64::from(u32::MAX) {
            return Ok(()); // undefined length: dicom-object refuses it here
        }
        if at + head + len > file_len {
            return Err(format!(
                "file meta element ({group:04X},{element:04X}) claims {} but the file holds {}",
                raw::human_bytes(len),
                raw::human_bytes(file_len)
            ));
        }
        at += head + len;
        read += head + len;
        if f.seek(SeekFrom::Start(at)).is_err() {
            return Ok(());
        }
    }
    Ok(())
}

/// Read one slice's pixels as `dtype` (already masked / sign-extended).
fn read_pixels(s: &Slice, dtype: DType, count: usize) -> Result<Voxels, VolumeError> {
    lengths_fit(&s.path).map_err(|e| dicom_err(&s.path, e))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_unit_of_decimal_strings() {
        assert_eq!(ds_half_unit("103.02"), Some(0.005));
        assert_eq!(ds_half_unit(" -125 "), Some(0.5));
        assert_eq!(ds_half_unit("-128.100006"), Some(0.5e-6));
        assert_eq!(ds_half_unit("1.5E+02"), Some(5.0));
        assert_eq!(ds_half_unit("2.5e-3"), Some(0.5e-4));
        assert_eq!(ds_half_unit("7."), Some(0.5));
        assert_eq!(ds_half_unit(""), None);
        assert_eq!(ds_half_unit("abc"), None);
    }

    #[test]
    fn least_squares_line() {
        // On a line: that line back, exactly.
        assert_eq!(fit_line(&[1.5, 2.75, 4.0, 5.25]), (1.5, 1.25));
        assert_eq!(fit_line(&[3.0, -1.0]), (3.0, -4.0));
        // y = 0, 0, 0, 1: slope 0.3, intercept 0.25 − 0.3 × 1.5 = −0.2.
        let (a, b) = fit_line(&[0.0, 0.0, 0.0, 1.0]);
        assert!((a + 0.2).abs() < 1e-12 && (b - 0.3).abs() < 1e-12, "{a} {b}");
    }

    #[test]
    fn minimax_line_deviation() {
        assert_eq!(minimax_deviation(&[0.0, 7.0]), 0.0);
        assert_eq!(minimax_deviation(&[2.0, 4.5, 7.0, 9.5]), 0.0);
        // Three points: half the middle one's distance from the chord.
        assert!((minimax_deviation(&[0.0, 1.25, 3.0]) - 0.125).abs() < 1e-12);
        // (0,0) (1,0) (2,0) (3,1): best line x/3 − 1/3, residuals ±1/3 at k = 0, 2, 3.
        assert!((minimax_deviation(&[0.0, 0.0, 0.0, 1.0]) - 1.0 / 3.0).abs() < 1e-12);
        // Never more than the least-squares line's largest residual, and
        // every line through two of the points deviates at least as much.
        let y: Vec<f64> = (0..40).map(|k| 2.0 * k as f64 + ((k * 37 % 11) as f64 - 5.0) * 0.01).collect();
        let dev = minimax_deviation(&y);
        let (a, b) = fit_line(&y);
        let ls = y.iter().enumerate().map(|(k, v)| (v - a - b * k as f64).abs()).fold(0.0, f64::max);
        assert!(dev <= ls + 1e-12 && dev > 0.0, "{dev} {ls}");
        for i in 0..y.len() {
            for j in i + 1..y.len() {
                let s = (y[j] - y[i]) / (j - i) as f64;
                let r: Vec<f64> = y.iter().enumerate().map(|(k, v)| v - (y[i] + s * (k as f64 - i as f64))).collect();
                let (lo, hi) = r.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| (l.min(x), h.max(x)));
                assert!(0.5 * (hi - lo) >= dev - 1e-12, "slope {s}: {} < {dev}", 0.5 * (hi - lo));
            }
        }
    }
}

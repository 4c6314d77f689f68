//! Volume loading: NIfTI-1/2, NRRD and DICOM series into one [`Volume`] type.
//!
//! This module owns reading medical volumes from disk. It knows nothing about
//! GPUs: voxels stay in their native type ([`Voxels`]) until the renderer
//! uploads them, and [`Volume::frame_f32`] gives scaled real values on demand.
//!
//! # Coordinate conventions
//!
//! * **Voxel index** `(i, j, k)`: `i` varies fastest in memory, then `j`, then
//!   `k`, then the frame `t` (`index = i + nx*(j + ny*(k + nz*t))`). Integer
//!   indices address voxel **centres**: voxel `(0,0,0)` is the centre of the
//!   first voxel, so the volume's outer faces lie at `-0.5` and `dims - 0.5`.
//! * **Texture coordinates**: `uvw = (ijk + 0.5) / dims`, so `uvw = 0` and
//!   `uvw = 1` are the outer faces and voxel centres sit at texel centres.
//! * **World**: RAS+ millimetres: `+x` = toward the patient's Right (x grows
//!   from the patient's left to right), `+y` = Anterior (toward the nose),
//!   `+z` = Superior (toward the top of the head).
//!   [`Volume::affine`] maps a voxel index to world with column vectors:
//!   `world = affine * [i, j, k, 1]`. Its first three columns are the world
//!   step per index, so [`Volume::spacing`] is their lengths; oblique and
//!   flipped grids are expressed in the affine, never by reordering voxels.
//! * NIfTI is RAS+ already (sform/qform are used unchanged, as nibabel does).
//!   NRRD (`space: left-posterior-superior`) and DICOM are LPS+: their x and y
//!   world axes are negated on load, i.e. `affine_ras = diag(-1,-1,1,1) * affine_lps`.
//!
//! # Values
//!
//! `real = stored * slope + intercept` ([`Volume::slope`], [`Volume::intercept`]).
//! For CT from DICOM this gives Hounsfield units.
//!
//! # Modality hint
//!
//! [`ModalityHint`] is only what the file says about itself, for picking a
//! display preset; it is never used to change values:
//! * DICOM: the Modality tag: `CT` → Ct, `MR` → Mr, `PT`/`NM` → Pet,
//!   `SEG` → Label, anything else → Unknown.
//! * NIfTI: intent code `NIFTI_INTENT_LABEL` (1002) → Label.
//! * NIfTI and NRRD (which have no modality field): integer data with no
//!   scaling (slope 1, intercept 0) and at most [`LABEL_MAX_DISTINCT`]
//!   distinct values → Label (masks, small atlases); otherwise Unknown.
//!   Atlases with more labels should carry intent code 1002.
//!
//! # Safety against bad files
//!
//! Every failure is a [`VolumeError`] whose message starts with the file (or
//! folder) path. Sizes use checked arithmetic; a header's claimed size is
//! checked against what the file holds *before* voxel memory is allocated
//! (for gzip, decompression is streamed and the buffer never grows past the
//! claimed size); volumes of more than [`MAX_SAMPLES`] samples (all frames
//! together) are refused. Loads of more than 16 MiB show an `indicatif`
//! progress bar on stderr when stderr is a terminal, and are quiet otherwise.

mod dicom;
mod files;
pub mod level;
pub use files::{Disk, Files, InMemory};
mod nifti;
mod nrrd;
mod raw;

use std::fmt;
use std::path::{Path, PathBuf};

use glam::DMat4;

/// Largest number of samples (voxels × frames) a single volume may have.
pub const MAX_SAMPLES: u64 = crate::limits::MAX_VOLUME_SAMPLES;

/// An integer volume with at most this many distinct values (and no scaling)
/// is hinted as [`ModalityHint::Label`].
pub const LABEL_MAX_DISTINCT: usize = 64;

/// A loaded volume (3D, or a 4D time series of `frames` 3D frames).
#[derive(Debug, Clone)]
pub struct Volume {
    /// The file or DICOM folder it came from.
    pub source: PathBuf,
    /// Grid size `[i, j, k]`, `i` fastest.
    pub dims: [usize; 3],
    /// Number of time steps (1 for a 3D volume).
    pub frames: usize,
    /// Millimetres per index step along i, j, k: the lengths of the first
    /// three affine columns; always positive.
    pub spacing: [f32; 3],
    /// Voxel index `(i,j,k,1)` → RAS+ world millimetres (`world = affine * v`).
    pub affine: DMat4,
    /// Stored values in their native type, x fastest, then y, z, t.
    pub voxels: Voxels,
    /// Real value = stored * slope + intercept.
    pub slope: f64,
    /// Real value = stored * slope + intercept.
    pub intercept: f64,
    /// What the file says about itself (see the module docs).
    pub kind_hint: ModalityHint,
    /// What the loader did to the data that the user should know, one
    /// sentence each (e.g. a DICOM series resampled onto a regular grid);
    /// empty for a volume loaded as stored. `volgraph info` prints them.
    pub notices: Vec<String>,
    /// [`Volume::value_range`], computed on first use (a scan of every
    /// voxel, too slow for each frame of a large volume).
    pub range_cache: RangeCache,
}

/// A volume's value range, computed once. A clone starts empty: a clone
/// (`Volume { voxels, ..v.clone() }`) may hold other voxels.
#[derive(Default)]
pub struct RangeCache(std::sync::OnceLock<(f32, f32)>);

impl Clone for RangeCache {
    fn clone(&self) -> Self {
        RangeCache::default()
    }
}

impl std::fmt::Debug for RangeCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RangeCache")
    }
}

/// Voxel storage in the file's native sample type (byte order already fixed).
#[derive(Clone, PartialEq)]
pub enum Voxels {
    U8(Vec<u8>),
    I8(Vec<i8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    U32(Vec<u32>),
    I32(Vec<i32>),
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// A hint for choosing a modality preset; see the module docs for the rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ModalityHint {
    Ct,
    Mr,
    Pet,
    Label,
    Unknown,
}

/// Why a volume could not be loaded. Every message starts with the path.
#[derive(Debug, thiserror::Error)]
pub enum VolumeError {
    /// The file could not be opened or read.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not a format this module reads.
    #[error("{}: unknown format: {detail}", path.display())]
    UnknownFormat { path: PathBuf, detail: String },
    /// The header is malformed or inconsistent (bad text, zero/negative dims...).
    #[error("{}: bad header: {detail}", path.display())]
    BadHeader { path: PathBuf, detail: String },
    /// The file ends before the header or the voxel data it announces.
    #[error("{}: truncated: {detail}", path.display())]
    Truncated { path: PathBuf, detail: String },
    /// A sample type this module does not read.
    #[error("{}: unsupported datatype {detail}", path.display())]
    UnsupportedDatatype { path: PathBuf, detail: String },
    /// A valid file using a feature this module does not read.
    #[error("{}: unsupported: {detail}", path.display())]
    Unsupported { path: PathBuf, detail: String },
    /// The volume exceeds [`MAX_SAMPLES`] or addressable memory.
    #[error("{}: too large: {detail}", path.display())]
    TooLarge { path: PathBuf, detail: String },
    /// The gzip stream is corrupt.
    #[error("{}: corrupt gzip data: {detail}", path.display())]
    Gzip { path: PathBuf, detail: String },
    /// DICOM slices are not on a regular grid.
    #[error("{}: uneven slice spacing: {detail}", path.display())]
    UnevenSpacing { path: PathBuf, detail: String },
    /// A DICOM folder or file problem (no slices, unreadable slice, missing tags...).
    #[error("{}: DICOM: {detail}", path.display())]
    Dicom { path: PathBuf, detail: String },
}

impl VolumeError {
    /// The file or folder the error is about.
    pub fn path(&self) -> &Path {
        match self {
            VolumeError::Io { path, .. }
            | VolumeError::UnknownFormat { path, .. }
            | VolumeError::BadHeader { path, .. }
            | VolumeError::Truncated { path, .. }
            | VolumeError::UnsupportedDatatype { path, .. }
            | VolumeError::Unsupported { path, .. }
            | VolumeError::TooLarge { path, .. }
            | VolumeError::Gzip { path, .. }
            | VolumeError::UnevenSpacing { path, .. }
            | VolumeError::Dicom { path, .. } => path,
        }
    }
}

/// Run `$body` with `$v` bound to the typed vector inside a [`Voxels`].
macro_rules! with_voxels {
    ($voxels:expr, $v:ident => $body:expr) => {
        match $voxels {
            Voxels::U8($v) => $body,
            Voxels::I8($v) => $body,
            Voxels::U16($v) => $body,
            Voxels::I16($v) => $body,
            Voxels::U32($v) => $body,
            Voxels::I32($v) => $body,
            Voxels::F32($v) => $body,
            Voxels::F64($v) => $body,
        }
    };
}

impl Voxels {
    /// Number of stored samples (all frames).
    pub fn len(&self) -> usize {
        with_voxels!(self, v => v.len())
    }

    /// True when no samples are stored.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The sample type's name, e.g. `"int16"`.
    pub fn type_name(&self) -> &'static str {
        match self {
            Voxels::U8(_) => "uint8",
            Voxels::I8(_) => "int8",
            Voxels::U16(_) => "uint16",
            Voxels::I16(_) => "int16",
            Voxels::U32(_) => "uint32",
            Voxels::I32(_) => "int32",
            Voxels::F32(_) => "float32",
            Voxels::F64(_) => "float64",
        }
    }
}

impl fmt::Debug for Voxels {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Voxels::{}[{}]", self.type_name(), self.len())
    }
}

/// Conversion of a stored sample to f64 for scaling.
trait ToF64: Copy {
    fn to_f64(self) -> f64;
    fn is_nan(self) -> bool {
        false
    }
}

macro_rules! to_f64_int {
    ($($t:ty),*) => {$(
        impl ToF64 for $t {
            #[inline]
            fn to_f64(self) -> f64 { self as f64 }
        }
    )*};
}
to_f64_int!(u8, i8, u16, i16, u32, i32);

impl ToF64 for f32 {
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline]
    fn is_nan(self) -> bool {
        f32::is_nan(self)
    }
}

impl ToF64 for f64 {
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn is_nan(self) -> bool {
        f64::is_nan(self)
    }
}

fn scaled_vec<T: ToF64>(src: &[T], slope: f64, intercept: f64) -> Vec<f32> {
    if slope == 1.0 && intercept == 0.0 {
        src.iter().map(|&x| x.to_f64() as f32).collect()
    } else {
        src.iter().map(|&x| (x.to_f64() * slope + intercept) as f32).collect()
    }
}

fn raw_min_max<T: ToF64>(src: &[T]) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    let mut any = false;
    for &x in src {
        if x.is_nan() {
            continue;
        }
        let v = x.to_f64();
        any = true;
        if v < lo {
            lo = v;
        }
        if v > hi {
            hi = v;
        }
    }
    any.then_some((lo, hi))
}

impl Volume {
    /// Number of voxels in one frame (`dims` product).
    pub fn voxel_count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// One frame as scaled real values, x fastest.
    ///
    /// # Panics
    /// If `t >= self.frames`.
    pub fn frame_f32(&self, t: usize) -> Vec<f32> {
        assert!(t < self.frames, "frame {t} out of range (volume has {} frames)", self.frames);
        let n = self.voxel_count();
        let (s, b) = (self.slope, self.intercept);
        with_voxels!(&self.voxels, v => scaled_vec(&v[t * n..(t + 1) * n], s, b))
    }

    /// A continuous frame index clamped to the frames this volume has:
    /// `[0, frames − 1]` (so always 0 for a 3D volume); NaN becomes 0.
    pub fn clamp_time(&self, t: f32) -> f32 {
        if t.is_nan() { 0.0 } else { t.clamp(0.0, (self.frames - 1) as f32) }
    }

    /// The volume at continuous time `t` (a frame index, clamped by
    /// [`Volume::clamp_time`]) as scaled real values, x fastest: per voxel
    /// `(1 − f)·frame[⌊t⌋] + f·frame[⌊t⌋ + 1]` with `f = t − ⌊t⌋`; an integer
    /// `t` is that frame exactly. The renderer uploads this and the CPU
    /// reference samples it, so both see the same numbers; blending before
    /// trilinear interpolation equals blending after, as both are linear.
    pub fn time_f32(&self, t: f32) -> Vec<f32> {
        let t = self.clamp_time(t);
        let i0 = t.floor() as usize;
        let f = t - i0 as f32;
        if f == 0.0 || i0 + 1 >= self.frames {
            return self.frame_f32(i0);
        }
        let mut a = self.frame_f32(i0);
        let b = self.frame_f32(i0 + 1);
        for (x, y) in a.iter_mut().zip(&b) {
            *x = (1.0 - f) * *x + f * *y;
        }
        a
    }

    /// The scaled value at voxel `(i, j, k)` of frame `t`.
    ///
    /// # Panics
    /// If the index is outside `dims` / `frames`.
    pub fn value(&self, i: usize, j: usize, k: usize, t: usize) -> f32 {
        let [nx, ny, nz] = self.dims;
        assert!(
            i < nx && j < ny && k < nz && t < self.frames,
            "voxel ({i},{j},{k},{t}) out of range (dims {nx}×{ny}×{nz}, {} frames)",
            self.frames
        );
        let idx = i + nx * (j + ny * (k + nz * t));
        let raw = with_voxels!(&self.voxels, v => v[idx].to_f64());
        (raw * self.slope + self.intercept) as f32
    }

    /// Minimum and maximum scaled value over all frames, ignoring NaN.
    /// Returns `(0.0, 0.0)` when there is no non-NaN value.
    pub fn value_range(&self) -> (f32, f32) {
        *self.range_cache.0.get_or_init(|| self.scan_value_range())
    }

    fn scan_value_range(&self) -> (f32, f32) {
        let Some((lo, hi)) = with_voxels!(&self.voxels, v => raw_min_max(v)) else {
            return (0.0, 0.0);
        };
        let a = (lo * self.slope + self.intercept) as f32;
        let b = (hi * self.slope + self.intercept) as f32;
        if a <= b { (a, b) } else { (b, a) }
    }

    /// World (RAS+ mm) → voxel index: the inverse of [`Volume::affine`].
    pub fn world_to_voxel(&self) -> DMat4 {
        self.affine.inverse()
    }
}

/// Load a volume, choosing the reader by extension (or folder):
/// `.nii`, `.nii.gz`, `.hdr`/`.img` (NIfTI-1/2), `.nrrd`, `.nhdr` (NRRD),
/// a folder (DICOM series: the largest series in it), or a `.dcm`/`.dicom`/
/// `.ima` file (the series that file belongs to, read from its folder).
/// Files with other names are recognised by their first bytes.
pub fn load(path: &Path) -> Result<Volume, VolumeError> {
    if !path.exists() {
        // The file system's own error, naming the path.
        std::fs::metadata(path).map_err(|e| raw::io_err(path, e))?;
    }
    load_from(&Disk, path)
}

/// [`load`] reading from `files` (the disk, or files in memory): NIfTI
/// (single files and `.hdr`/`.img` pairs) and NRRD (attached, or detached
/// with its data file among `files`); DICOM series only from a folder on disk.
pub fn load_from(files: &dyn Files, path: &Path) -> Result<Volume, VolumeError> {
    if files.is_dir(path) {
        return dicom::load_folder(path, None);
    }
    if !files.is_file(path) {
        return Err(raw::io_err(path, std::io::Error::new(std::io::ErrorKind::NotFound, "no such file")));
    }
    let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let ends = |s: &str| name.ends_with(s);
    if ends(".nii") || ends(".nii.gz") || ends(".hdr") || ends(".img") {
        return nifti::load(files, path);
    }
    if ends(".nrrd") || ends(".nhdr") {
        return nrrd::load(files, path);
    }
    if ends(".dcm") || ends(".dicom") || ends(".ima") {
        return dicom_file(files, path);
    }
    // Unknown name: sniff.
    let head = raw::read_prefix(files, path, 132)?;
    if head.is_empty() {
        return Err(VolumeError::UnknownFormat { path: path.to_path_buf(), detail: "empty file".into() });
    }
    if head.starts_with(b"NRRD") {
        return nrrd::load(files, path);
    }
    if head.len() >= 132 && &head[128..132] == b"DICM" {
        return dicom_file(files, path);
    }
    if head.starts_with(&[0x1f, 0x8b]) || nifti::looks_like_header(&head) {
        return nifti::load(files, path);
    }
    Err(VolumeError::UnknownFormat {
        path: path.to_path_buf(),
        detail: "not NIfTI (.nii, .nii.gz), NRRD (.nrrd, .nhdr) or DICOM (folder, .dcm)".into(),
    })
}

/// A DICOM file's series, read from its folder: on disk only.
fn dicom_file(files: &dyn Files, path: &Path) -> Result<Volume, VolumeError> {
    if !files.is_dir(path.parent().unwrap_or(Path::new("."))) {
        return Err(VolumeError::Unsupported {
            path: path.to_path_buf(),
            detail: "a DICOM series is read from its folder on disk; from memory, give NIfTI or NRRD".into(),
        });
    }
    dicom::load_file_series(path)
}

/// Pick the modality hint for formats without a modality field (and for
/// arrays handed over in memory, so they are hinted as their files would be).
pub fn guess_hint(voxels: &Voxels, slope: f64, intercept: f64) -> ModalityHint {
    if slope == 1.0 && intercept == 0.0 && raw::few_distinct(voxels, LABEL_MAX_DISTINCT) {
        ModalityHint::Label
    } else {
        ModalityHint::Unknown
    }
}

/// Spacing (column lengths) of an affine; `None` if not finite and positive.
fn spacing_of(affine: &DMat4) -> Option<[f32; 3]> {
    let mut s = [0f32; 3];
    for (c, out) in s.iter_mut().enumerate() {
        let len = affine.col(c).truncate().length();
        if !len.is_finite() || len <= 0.0 {
            return None;
        }
        *out = len as f32;
    }
    Some(s)
}

/// True when the affine is finite and invertible (not degenerate): what
/// every loader (and an array handed over in memory) must have.
pub fn affine_ok(affine: &DMat4) -> bool {
    let finite = affine.to_cols_array().iter().all(|x| x.is_finite());
    if !finite || spacing_of(affine).is_none() {
        return false;
    }
    let m3 = glam::DMat3::from_mat4(*affine);
    let scale: f64 = (0..3).map(|c| m3.col(c).length()).product();
    m3.determinant().abs() > 1e-9 * scale
}

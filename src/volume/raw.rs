//! Shared low-level reading helpers for the format readers: sample types and
//! byte order, checked size arithmetic, capped streaming reads of voxel data
//! (never allocating more than the header claims, never trusting it before
//! bytes arrive), the optional progress bar, and the label heuristic.

use std::io::{self, IsTerminal, Read};
use std::path::Path;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::{MAX_SAMPLES, VolumeError, Voxels};

/// Loads larger than this show a progress bar (when stderr is a terminal).
pub(crate) const PROGRESS_MIN_BYTES: u64 = 16 * 1024 * 1024;

/// Deflate cannot compress better than about 1032:1, so a gzip file of `n`
/// bytes cannot hold more than `n * 1032` bytes of data.
pub(crate) const DEFLATE_MAX_RATIO: u64 = 1032;

/// Bytes read per step when streaming voxel data.
const CHUNK: usize = 1 << 20;

pub(crate) fn io_err(path: &Path, source: io::Error) -> VolumeError {
    VolumeError::Io { path: path.to_path_buf(), source }
}

/// The first `n` bytes of a file (fewer if the file is shorter).
pub(crate) fn read_prefix(files: &dyn super::Files, path: &Path, n: usize) -> Result<Vec<u8>, VolumeError> {
    let (f, _) = files.open(path).map_err(|e| io_err(path, e))?;
    let mut buf = Vec::with_capacity(n);
    f.take(n as u64).read_to_end(&mut buf).map_err(|e| io_err(path, e))?;
    Ok(buf)
}

/// Stored sample type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum DType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
    F64,
}

impl DType {
    pub(crate) fn size(self) -> u64 {
        match self {
            DType::U8 | DType::I8 => 1,
            DType::U16 | DType::I16 => 2,
            DType::U32 | DType::I32 | DType::F32 => 4,
            DType::F64 => 8,
        }
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            DType::U8 => "uint8",
            DType::I8 => "int8",
            DType::U16 => "uint16",
            DType::I16 => "int16",
            DType::U32 => "uint32",
            DType::I32 => "int32",
            DType::F32 => "float32",
            DType::F64 => "float64",
        }
    }
}

/// `17.3 MB`, `2.1 kB`, `12 bytes` (decimal units).
pub(crate) fn human_bytes(n: u64) -> String {
    let f = n as f64;
    if n >= 1_000_000_000 {
        format!("{:.1} GB", f / 1e9)
    } else if n >= 1_000_000 {
        format!("{:.1} MB", f / 1e6)
    } else if n >= 1_000 {
        format!("{:.1} kB", f / 1e3)
    } else {
        format!("{n} bytes")
    }
}

/// `233×197×189` or `17×21×3×20` for 4D.
pub(crate) fn shape_str(dims: [u64; 3], frames: u64) -> String {
    let mut s = format!("{}×{}×{}", dims[0], dims[1], dims[2]);
    if frames != 1 {
        s.push_str(&format!("×{frames}"));
    }
    s
}

/// Checked size of a volume: `(samples, bytes)`; refuses more than
/// [`MAX_SAMPLES`] samples or sizes that overflow.
pub(crate) fn checked_size(path: &Path, dims: [u64; 3], frames: u64, dtype: DType) -> Result<(usize, u64), VolumeError> {
    let too_large = |why: String| VolumeError::TooLarge { path: path.to_path_buf(), detail: why };
    let samples = dims
        .iter()
        .try_fold(frames, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| too_large(format!("{} samples overflow 64-bit arithmetic", shape_str(dims, frames))))?;
    if samples > MAX_SAMPLES {
        return Err(too_large(format!("{} = {samples} samples is more than the limit of {MAX_SAMPLES} (2^31)", shape_str(dims, frames))));
    }
    let bytes = samples.checked_mul(dtype.size()).ok_or_else(|| too_large("byte size overflows".into()))?;
    let samples_usize = usize::try_from(samples).map_err(|_| too_large(format!("{samples} samples do not fit in memory addresses")))?;
    usize::try_from(bytes).map_err(|_| too_large(format!("{bytes} bytes do not fit in memory addresses")))?;
    Ok((samples_usize, bytes))
}

/// A progress bar for a load of `total` bytes, only when worthwhile and
/// stderr is a terminal.
pub(crate) fn progress(total: u64, path: &Path) -> Option<ProgressBar> {
    if total <= PROGRESS_MIN_BYTES || !io::stderr().is_terminal() {
        return None;
    }
    let pb = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
    let style =
        ProgressStyle::with_template("{msg} [{bar:40}] {bytes}/{total_bytes} ({eta})").unwrap_or_else(|_| ProgressStyle::default_bar());
    pb.set_style(style);
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| path.display().to_string());
    pb.set_message(format!("loading {name}"));
    Some(pb)
}

/// Why a voxel read stopped.
#[derive(Debug)]
pub(crate) enum ReadFail {
    /// The stream ended after this many bytes of voxel data.
    Short(u64),
    /// A read failed (for gzip streams: corrupt data).
    Io(io::Error),
}

/// Read and discard `n` bytes; returns how many were available.
pub(crate) fn skip<R: Read>(r: &mut R, n: u64) -> io::Result<u64> {
    io::copy(&mut r.by_ref().take(n), &mut io::sink())
}

/// Fill `buf` completely; on EOF returns how many bytes were read.
fn fill<R: Read>(r: &mut R, buf: &mut [u8]) -> Result<(), (usize, io::Error)> {
    let mut filled = 0;
    while filled < buf.len() {
        match r.read(&mut buf[filled..]) {
            Ok(0) => {
                return Err((filled, io::Error::new(io::ErrorKind::UnexpectedEof, "end of data")));
            }
            Ok(n) => filled += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err((filled, e)),
        }
    }
    Ok(())
}

trait Sample: Copy {
    const SIZE: usize;
    fn decode(b: &[u8], big: bool) -> Self;
}

macro_rules! sample {
    ($($t:ty),*) => {$(
        impl Sample for $t {
            const SIZE: usize = std::mem::size_of::<$t>();
            #[inline]
            fn decode(b: &[u8], big: bool) -> Self {
                let mut a = [0u8; std::mem::size_of::<$t>()];
                a.copy_from_slice(b);
                if big { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }
            }
        }
    )*};
}
sample!(u8, i8, u16, i16, u32, i32, f32, f64);

/// Capacity to grow to: geometric, but never past `count`.
fn next_cap(cur: usize, len: usize, step: usize, count: usize) -> usize {
    cur.saturating_mul(2).max(len + step).min(count)
}

fn read_typed<T: Sample, R: Read>(
    r: &mut R,
    count: usize,
    big: bool,
    prealloc: bool,
    pb: Option<&ProgressBar>,
) -> Result<Vec<T>, ReadFail> {
    let mut out: Vec<T> = Vec::new();
    if prealloc {
        out.reserve_exact(count);
    }
    let per_chunk = (CHUNK / T::SIZE).max(1);
    let mut buf = vec![0u8; per_chunk.min(count).max(1) * T::SIZE];
    while out.len() < count {
        let n = (count - out.len()).min(per_chunk);
        let bytes = &mut buf[..n * T::SIZE];
        if let Err((got, e)) = fill(r, bytes) {
            let done = (out.len() * T::SIZE + got) as u64;
            return Err(if e.kind() == io::ErrorKind::UnexpectedEof { ReadFail::Short(done) } else { ReadFail::Io(e) });
        }
        if out.capacity() - out.len() < n {
            let cap = next_cap(out.capacity(), out.len(), n, count);
            out.reserve_exact(cap - out.len());
        }
        if T::SIZE == 1 {
            // u8 / i8: no byte order; decode is a plain copy.
            out.extend(bytes.iter().map(|&b| T::decode(&[b], false)));
        } else {
            out.extend(bytes.chunks_exact(T::SIZE).map(|c| T::decode(c, big)));
        }
        if let Some(pb) = pb {
            pb.inc(bytes.len() as u64);
        }
    }
    Ok(out)
}

/// Read exactly `count` samples of `dtype` from `r`.
///
/// With `prealloc` the whole buffer is reserved up front (only do that when
/// the source is known to hold the data, e.g. a checked file length);
/// otherwise the buffer grows as data arrives, never past `count`.
pub(crate) fn read_voxels<R: Read>(
    r: &mut R,
    dtype: DType,
    big_endian: bool,
    count: usize,
    prealloc: bool,
    pb: Option<&ProgressBar>,
) -> Result<Voxels, ReadFail> {
    let v = match dtype {
        DType::U8 => Voxels::U8(read_u8(r, count, prealloc, pb)?),
        DType::I8 => Voxels::I8(read_typed(r, count, big_endian, prealloc, pb)?),
        DType::U16 => Voxels::U16(read_typed(r, count, big_endian, prealloc, pb)?),
        DType::I16 => Voxels::I16(read_typed(r, count, big_endian, prealloc, pb)?),
        DType::U32 => Voxels::U32(read_typed(r, count, big_endian, prealloc, pb)?),
        DType::I32 => Voxels::I32(read_typed(r, count, big_endian, prealloc, pb)?),
        DType::F32 => Voxels::F32(read_typed(r, count, big_endian, prealloc, pb)?),
        DType::F64 => Voxels::F64(read_typed(r, count, big_endian, prealloc, pb)?),
    };
    Ok(v)
}

/// Fast path for bytes: read straight into the output.
fn read_u8<R: Read>(r: &mut R, count: usize, prealloc: bool, pb: Option<&ProgressBar>) -> Result<Vec<u8>, ReadFail> {
    let mut out: Vec<u8> = Vec::new();
    if prealloc {
        out.reserve_exact(count);
    }
    while out.len() < count {
        let n = (count - out.len()).min(CHUNK);
        if out.capacity() - out.len() < n {
            let cap = next_cap(out.capacity(), out.len(), n, count);
            out.reserve_exact(cap - out.len());
        }
        let start = out.len();
        out.resize(start + n, 0);
        if let Err((got, e)) = fill(r, &mut out[start..]) {
            let done = (start + got) as u64;
            return Err(if e.kind() == io::ErrorKind::UnexpectedEof { ReadFail::Short(done) } else { ReadFail::Io(e) });
        }
        if let Some(pb) = pb {
            pb.inc(n as u64);
        }
    }
    Ok(out)
}

/// Decode an in-memory little/big-endian byte slice of exactly
/// `count * dtype.size()` bytes (callers check the length).
pub(crate) fn decode_slice(bytes: &[u8], dtype: DType, big_endian: bool, count: usize) -> Voxels {
    let mut r = bytes;
    // Reading from a slice that holds the data cannot fail.
    read_voxels(&mut r, dtype, big_endian, count, true, None).unwrap_or_else(|_| empty(dtype))
}

fn empty(dtype: DType) -> Voxels {
    match dtype {
        DType::U8 => Voxels::U8(Vec::new()),
        DType::I8 => Voxels::I8(Vec::new()),
        DType::U16 => Voxels::U16(Vec::new()),
        DType::I16 => Voxels::I16(Vec::new()),
        DType::U32 => Voxels::U32(Vec::new()),
        DType::I32 => Voxels::I32(Vec::new()),
        DType::F32 => Voxels::F32(Vec::new()),
        DType::F64 => Voxels::F64(Vec::new()),
    }
}

/// True when `voxels` is an integer type with at most `max` distinct values.
pub(crate) fn few_distinct(voxels: &Voxels, max: usize) -> bool {
    fn small<I: Iterator<Item = usize>>(it: I, table: usize, max: usize) -> bool {
        let mut seen = vec![false; table];
        let mut n = 0;
        for x in it {
            if !seen[x] {
                seen[x] = true;
                n += 1;
                if n > max {
                    return false;
                }
            }
        }
        true
    }
    fn wide<I: Iterator<Item = u32>>(it: I, max: usize) -> bool {
        let mut seen = std::collections::HashSet::new();
        for x in it {
            if seen.insert(x) && seen.len() > max {
                return false;
            }
        }
        true
    }
    match voxels {
        Voxels::U8(v) => small(v.iter().map(|&x| x as usize), 256, max),
        Voxels::I8(v) => small(v.iter().map(|&x| x as u8 as usize), 256, max),
        Voxels::U16(v) => small(v.iter().map(|&x| x as usize), 65536, max),
        Voxels::I16(v) => small(v.iter().map(|&x| x as u16 as usize), 65536, max),
        Voxels::U32(v) => wide(v.iter().copied(), max),
        Voxels::I32(v) => wide(v.iter().map(|&x| x as u32), max),
        Voxels::F32(_) | Voxels::F64(_) => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn human_bytes_units() {
        assert_eq!(human_bytes(12), "12 bytes");
        assert_eq!(human_bytes(2_100), "2.1 kB");
        assert_eq!(human_bytes(17_350_398), "17.4 MB");
        assert_eq!(human_bytes(4_294_967_296), "4.3 GB");
    }

    #[test]
    fn checked_size_limits() {
        let p = Path::new("x.nii");
        assert_eq!(checked_size(p, [2, 3, 4], 5, DType::I16).unwrap(), (120, 240));
        assert!(matches!(checked_size(p, [1 << 11, 1 << 10, 1 << 10], 2, DType::U8), Err(VolumeError::TooLarge { .. })));
        assert!(checked_size(p, [1 << 31, 1, 1], 1, DType::F64).is_ok());
        assert!(matches!(checked_size(p, [u64::MAX, 2, 1], 1, DType::U8), Err(VolumeError::TooLarge { .. })));
    }

    #[test]
    fn read_voxels_short_and_byte_order() {
        let bytes = [0x12u8, 0x34, 0x56, 0x78];
        let v = read_voxels(&mut &bytes[..], DType::U16, true, 2, false, None).unwrap();
        assert_eq!(v, Voxels::U16(vec![0x1234, 0x5678]));
        let v = read_voxels(&mut &bytes[..], DType::U16, false, 2, false, None).unwrap();
        assert_eq!(v, Voxels::U16(vec![0x3412, 0x7856]));
        match read_voxels(&mut &bytes[..], DType::F64, false, 1, false, None) {
            Err(ReadFail::Short(4)) => {}
            other => panic!("{other:?}"),
        }
        match read_voxels(&mut &bytes[..], DType::U8, false, 9, false, None) {
            Err(ReadFail::Short(4)) => {}
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn distinct_counting() {
        assert!(few_distinct(&Voxels::U8(vec![0, 1, 2, 1, 0]), 3));
        assert!(!few_distinct(&Voxels::U8((0..=255).collect()), 64));
        assert!(few_distinct(&Voxels::I16(vec![-5, 7, -5]), 2));
        assert!(!few_distinct(&Voxels::I32((0..100).collect()), 64));
        assert!(!few_distinct(&Voxels::F32(vec![0.0]), 64));
    }
}

//! NRRD reader: attached `.nrrd` and detached `.nhdr` + data file.
//!
//! This module owns the NRRD text header parser (written here: there is no
//! maintained crate that reads the full header) and the data encodings.
//!
//! Supported:
//! * `NRRD000N` magic, `field: value` lines (keys case-insensitive,
//!   `key:=value` pairs and `#` comments ignored), header ends at the first
//!   empty line (attached data follows) or at the end of a detached header.
//! * `dimension` 3, or 4 when the 4th (slowest) axis is time/list (its
//!   `space directions` entry is `none`): it becomes [`Volume::frames`].
//! * `type`: `uchar`, `signed char`, `short`, `ushort`, `int`, `uint`,
//!   `float`, `double` and their aliases (`uint8`, `int16_t`, `unsigned short
//!   int`...); 64-bit integers and `block` are unsupported.
//! * `encoding`: `raw`, `gzip`/`gz`, `ascii`/`text`/`txt`; `endian`
//!   (missing → little); `byte skip` (−1 for raw: data at the end of the
//!   file; for gzip applied after decompression) and `line skip`.
//! * `data file:`/`datafile:` relative to the header's folder (single file;
//!   `LIST` and printf-style file series are unsupported).
//! * Geometry: `space` = `right-anterior-superior`/`RAS`,
//!   `left-posterior-superior`/`LPS`, `left-anterior-superior`/`LAS`,
//!   `scanner-xyz` (taken as LPS), `3D-right-handed` (taken as RAS), or only
//!   `space dimension: 3` (no flip); `space directions` give the affine
//!   columns, `space origin` the translation (centre of the first sample).
//!   Without directions, `spacings` (NaN/missing → 1) give a diagonal affine.
//!   LPS/LAS world axes are negated into RAS+.

use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};

use flate2::bufread::MultiGzDecoder;
use glam::{DMat4, DVec4};

use super::raw::{self, DType, ReadFail};
use super::{Files, Volume, VolumeError, Voxels, affine_ok, guess_hint, spacing_of};

/// Longest header accepted.
const MAX_HEADER: u64 = 1 << 20;

fn bad(path: &Path, detail: impl Into<String>) -> VolumeError {
    VolumeError::BadHeader { path: path.to_path_buf(), detail: detail.into() }
}

fn unsupported(path: &Path, detail: impl Into<String>) -> VolumeError {
    VolumeError::Unsupported { path: path.to_path_buf(), detail: detail.into() }
}

fn truncated(path: &Path, detail: impl Into<String>) -> VolumeError {
    VolumeError::Truncated { path: path.to_path_buf(), detail: detail.into() }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Encoding {
    Raw,
    Gzip,
    Ascii,
}

/// World axis signs to go from the file's space to RAS+.
fn space_flip(path: &Path, space: &str) -> Result<[f64; 3], VolumeError> {
    Ok(match space.trim().to_ascii_lowercase().as_str() {
        "right-anterior-superior" | "ras" | "3d-right-handed" => [1.0, 1.0, 1.0],
        "left-posterior-superior" | "lps" | "scanner-xyz" => [-1.0, -1.0, 1.0],
        "left-anterior-superior" | "las" => [-1.0, 1.0, 1.0],
        other => {
            return Err(unsupported(
                path,
                format!(
                    "space \"{other}\" (supported: right-anterior-superior, left-posterior-superior, left-anterior-superior, scanner-xyz, 3D-right-handed)"
                ),
            ));
        }
    })
}

fn parse_type(path: &Path, t: &str) -> Result<DType, VolumeError> {
    let t = t.trim().to_ascii_lowercase();
    let t = t.split_whitespace().collect::<Vec<_>>().join(" ");
    Ok(match t.as_str() {
        "signed char" | "int8" | "int8_t" => DType::I8,
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => DType::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => DType::I16,
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => DType::U16,
        "int" | "signed int" | "int32" | "int32_t" => DType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => DType::U32,
        "float" => DType::F32,
        "double" => DType::F64,
        "longlong"
        | "long long"
        | "long long int"
        | "signed long long"
        | "signed long long int"
        | "int64"
        | "int64_t"
        | "ulonglong"
        | "unsigned long long"
        | "unsigned long long int"
        | "uint64"
        | "uint64_t"
        | "block" => {
            return Err(VolumeError::UnsupportedDatatype {
                path: path.to_path_buf(),
                detail: format!("\"{t}\"; supported: uchar, signed char, ushort, short, uint, int, float, double"),
            });
        }
        _ => return Err(bad(path, format!("unknown type \"{t}\""))),
    })
}

/// Parse `(a,b,c) none (d,e,f)` into vectors (`None` for `none`).
fn parse_vectors(s: &str) -> Result<Vec<Option<Vec<f64>>>, String> {
    let mut out = Vec::new();
    let mut rest = s.trim();
    while !rest.is_empty() {
        if let Some(after) = rest.strip_prefix('(') {
            let end = after.find(')').ok_or_else(|| format!("missing ')' in \"{s}\""))?;
            let inner = &after[..end];
            let v: Result<Vec<f64>, String> = inner
                .split(',')
                .map(|x| x.trim().parse::<f64>().map_err(|_| format!("\"{}\" is not a number in \"{s}\"", x.trim())))
                .collect();
            out.push(Some(v?));
            rest = after[end + 1..].trim_start();
        } else if rest.as_bytes().get(..4).is_some_and(|w| w.eq_ignore_ascii_case(b"none")) {
            // Compared as bytes: text that is not ASCII must not be sliced mid-character.
            out.push(None);
            rest = rest[4..].trim_start();
        } else {
            return Err(format!("expected \"(x,y,z)\" or \"none\" in \"{s}\""));
        }
        if out.len() > 16 {
            return Err(format!("too many vectors in \"{s}\""));
        }
    }
    Ok(out)
}

fn vec3(path: &Path, field: &str, v: &[f64]) -> Result<[f64; 3], VolumeError> {
    if v.len() != 3 {
        return Err(bad(path, format!("{field}: vectors must have 3 components, got {}", v.len())));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(bad(path, format!("{field}: non-finite component in {v:?}")));
    }
    Ok([v[0], v[1], v[2]])
}

struct HeaderText {
    fields: Vec<(String, String)>,
    /// Bytes of the file taken by the header (including the blank line).
    len: u64,
}

impl HeaderText {
    fn get(&self, key: &str) -> Option<&str> {
        self.fields.iter().rev().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
}

fn read_header_text<R: BufRead>(path: &Path, r: &mut R) -> Result<HeaderText, VolumeError> {
    let mut fields = Vec::new();
    let mut len = 0u64;
    let mut line = Vec::new();
    let mut n = 0usize;
    loop {
        line.clear();
        let got = r.by_ref().take(MAX_HEADER + 1 - len.min(MAX_HEADER)).read_until(b'\n', &mut line).map_err(|e| raw::io_err(path, e))?;
        if got == 0 {
            if n == 0 {
                return Err(truncated(path, "file is empty; a NRRD file starts with \"NRRD000X\""));
            }
            break; // end of a detached header
        }
        len += got as u64;
        if len > MAX_HEADER {
            return Err(bad(path, format!("header is longer than {MAX_HEADER} bytes without an empty line ending it")));
        }
        n += 1;
        let text = std::str::from_utf8(&line).map_err(|_| bad(path, format!("line {n} is not text (invalid UTF-8)")))?;
        let text = text.trim_end_matches(['\n', '\r']);
        if n == 1 {
            let ok = text.len() >= 8 && text.starts_with("NRRD000") && text.as_bytes()[7].is_ascii_digit();
            if !ok {
                let shown: String = text.chars().take(16).collect();
                return Err(bad(path, format!("not a NRRD file: first line must be \"NRRD000X\", got \"{}\"", shown.escape_debug())));
            }
            continue;
        }
        if text.trim().is_empty() {
            break; // attached data follows
        }
        if text.starts_with('#') || text.contains(":=") {
            continue;
        }
        let Some((k, v)) = text.split_once(':') else {
            let shown: String = text.chars().take(40).collect();
            return Err(bad(path, format!("line {n}: expected \"field: value\", got \"{}\"", shown.escape_debug())));
        };
        fields.push((k.trim().to_ascii_lowercase(), v.trim().to_string()));
    }
    Ok(HeaderText { fields, len })
}

fn parse_int(path: &Path, field: &str, v: &str) -> Result<i64, VolumeError> {
    v.trim().parse::<i64>().map_err(|_| bad(path, format!("{field}: \"{v}\" is not an integer")))
}

/// Skip `n` lines of `r`; returns the bytes skipped.
fn skip_lines<R: BufRead>(r: &mut R, n: u64) -> std::io::Result<Option<u64>> {
    let mut total = 0u64;
    for _ in 0..n {
        loop {
            let buf = r.fill_buf()?;
            if buf.is_empty() {
                return Ok(None);
            }
            if let Some(pos) = buf.iter().position(|&b| b == b'\n') {
                r.consume(pos + 1);
                total += pos as u64 + 1;
                break;
            }
            let l = buf.len();
            r.consume(l);
            total += l as u64;
        }
    }
    Ok(Some(total))
}

pub(super) fn load(files: &dyn Files, path: &Path) -> Result<Volume, VolumeError> {
    let (mut reader, file_len) = files.open(path).map_err(|e| raw::io_err(path, e))?;
    let hdr = read_header_text(path, &mut reader)?;

    let need = |key: &str| hdr.get(key).ok_or_else(|| bad(path, format!("missing required field \"{key}\"")));

    let dimension = parse_int(path, "dimension", need("dimension")?)?;
    if dimension < 1 {
        return Err(bad(path, format!("dimension: {dimension} must be at least 1")));
    }
    if !(3..=4).contains(&dimension) {
        return Err(unsupported(path, format!("dimension {dimension}: only 3D volumes and 4D time series are supported")));
    }
    let nd = dimension as usize;
    let dtype = parse_type(path, need("type")?)?;

    let sizes_text = need("sizes")?;
    let mut sizes = Vec::new();
    for tok in sizes_text.split_whitespace() {
        let s = parse_int(path, "sizes", tok)?;
        if s <= 0 {
            return Err(bad(path, format!("sizes: \"{sizes_text}\": every size must be at least 1")));
        }
        sizes.push(s as u64);
    }
    if sizes.len() != nd {
        return Err(bad(path, format!("sizes: \"{sizes_text}\" has {} values but dimension is {nd}", sizes.len())));
    }
    let dims = [sizes[0], sizes[1], sizes[2]];
    let frames = if nd == 4 { sizes[3] } else { 1 };
    let (count, bytes) = raw::checked_size(path, dims, frames, dtype)?;

    let encoding = match need("encoding")?.to_ascii_lowercase().as_str() {
        "raw" => Encoding::Raw,
        "gzip" | "gz" => Encoding::Gzip,
        "ascii" | "text" | "txt" => Encoding::Ascii,
        other @ ("bzip2" | "bz2" | "hex" | "zrl") => {
            return Err(unsupported(path, format!("encoding \"{other}\" (supported: raw, gzip, ascii)")));
        }
        other => return Err(bad(path, format!("unknown encoding \"{other}\""))),
    };
    let big = match hdr.get("endian").map(|s| s.to_ascii_lowercase()) {
        None => false,
        Some(e) if e == "little" => false,
        Some(e) if e == "big" => true,
        Some(e) => return Err(bad(path, format!("endian: \"{e}\" is not little or big"))),
    };

    // Geometry.
    let flip = match hdr.get("space") {
        Some(s) => space_flip(path, s)?,
        None => [1.0, 1.0, 1.0],
    };
    if let Some(sd) = hdr.get("space dimension") {
        let sd = parse_int(path, "space dimension", sd)?;
        if sd != 3 {
            return Err(unsupported(path, format!("space dimension {sd} (only 3 is supported)")));
        }
    }
    let origin = match hdr.get("space origin") {
        Some(s) => {
            let v = parse_vectors(s).map_err(|e| bad(path, format!("space origin: {e}")))?;
            match v.as_slice() {
                [Some(v)] => vec3(path, "space origin", v)?,
                _ => {
                    return Err(bad(path, format!("space origin: expected one \"(x,y,z)\", got \"{s}\"")));
                }
            }
        }
        None => [0.0; 3],
    };
    let cols: [[f64; 3]; 3] = if let Some(s) = hdr.get("space directions") {
        let v = parse_vectors(s).map_err(|e| bad(path, format!("space directions: {e}")))?;
        if v.len() != nd {
            return Err(bad(path, format!("space directions: {} entries but dimension is {nd}", v.len())));
        }
        let mut cols = [[0.0; 3]; 3];
        for (axis, col) in cols.iter_mut().enumerate() {
            match &v[axis] {
                Some(d) => *col = vec3(path, "space directions", d)?,
                None => {
                    return Err(unsupported(
                        path,
                        format!("axis {axis} is not spatial (space direction \"none\"); only the 4th axis may be non-spatial (time)"),
                    ));
                }
            }
        }
        if nd == 4 && v[3].is_some() {
            return Err(unsupported(path, "4 spatial axes; the 4th axis must be \"none\" (time)"));
        }
        cols
    } else {
        let mut sp = [1.0f64; 3];
        if let Some(s) = hdr.get("spacings") {
            let toks: Vec<&str> = s.split_whitespace().collect();
            if toks.len() != nd {
                return Err(bad(path, format!("spacings: {} values but dimension is {nd}", toks.len())));
            }
            for (axis, out) in sp.iter_mut().enumerate() {
                let x: f64 = toks[axis].parse().map_err(|_| bad(path, format!("spacings: \"{}\" is not a number", toks[axis])))?;
                if x.is_finite() && x != 0.0 {
                    *out = x.abs();
                }
            }
        }
        [[sp[0], 0.0, 0.0], [0.0, sp[1], 0.0], [0.0, 0.0, sp[2]]]
    };
    let f = DVec4::new(flip[0], flip[1], flip[2], 1.0);
    let col = |c: [f64; 3], w: f64| DVec4::new(c[0], c[1], c[2], w) * f;
    let affine = DMat4::from_cols(col(cols[0], 0.0), col(cols[1], 0.0), col(cols[2], 0.0), col(origin, 1.0));
    if !affine_ok(&affine) {
        return Err(bad(path, format!("space directions {cols:?} are degenerate (zero, parallel or non-finite)")));
    }
    let spacing = spacing_of(&affine).unwrap_or([1.0; 3]);

    // Data source.
    let line_skip = match hdr.get("line skip").or(hdr.get("lineskip")) {
        Some(v) => {
            let n = parse_int(path, "line skip", v)?;
            if n < 0 {
                return Err(bad(path, format!("line skip: {n} must not be negative")));
            }
            n as u64
        }
        None => 0,
    };
    let byte_skip = match hdr.get("byte skip").or(hdr.get("byteskip")) {
        Some(v) => {
            let n = parse_int(path, "byte skip", v)?;
            if n < -1 {
                return Err(bad(path, format!("byte skip: {n} must be -1 or more")));
            }
            n
        }
        None => 0,
    };
    if byte_skip == -1 && encoding != Encoding::Raw {
        return Err(bad(path, "byte skip: -1 is only allowed with raw encoding"));
    }

    let data_file = hdr.get("data file").or(hdr.get("datafile"));
    let (data_path, mut data, data_len, mut pos) = match data_file {
        Some(df) => {
            let df = df.trim();
            if df.starts_with("LIST") || df.contains('%') || df.split_whitespace().count() > 1 {
                return Err(unsupported(path, format!("data file \"{df}\": multi-file data is not supported")));
            }
            let p = PathBuf::from(df);
            let p = if p.is_absolute() { p } else { path.parent().unwrap_or(Path::new("")).join(p) };
            let (f, len) = files.open(&p).map_err(|e| raw::io_err(&p, e))?;
            (p, f, len, 0u64)
        }
        None => {
            if hdr.len >= file_len {
                return Err(truncated(path, "header has no \"data file\" field and no data follows it (no empty line ends the header)"));
            }
            (path.to_path_buf(), reader, file_len, hdr.len)
        }
    };

    let shape = format!("{} {}", raw::shape_str(dims, frames), dtype.name());
    match skip_lines(&mut data, line_skip).map_err(|e| raw::io_err(&data_path, e))? {
        Some(n) => pos += n,
        None => {
            return Err(truncated(&data_path, format!("line skip {line_skip} goes past the end of the file")));
        }
    }

    let pb = raw::progress(bytes, &data_path);
    let voxels = match encoding {
        Encoding::Raw => {
            let start = if byte_skip == -1 {
                if data_len < bytes {
                    return Err(truncated(
                        &data_path,
                        format!(
                            "sizes say {shape} ({}) but the data file has only {}",
                            raw::human_bytes(bytes),
                            raw::human_bytes(data_len)
                        ),
                    ));
                }
                data_len - bytes
            } else {
                pos.saturating_add(byte_skip as u64)
            };
            let avail = data_len.saturating_sub(start);
            if avail < bytes || start < pos {
                return Err(truncated(
                    &data_path,
                    format!(
                        "sizes say {shape} ({}) but only {} of data follow byte {start}",
                        raw::human_bytes(bytes),
                        raw::human_bytes(avail)
                    ),
                ));
            }
            raw::skip(&mut data, start - pos).map_err(|e| raw::io_err(&data_path, e))?;
            raw::read_voxels(&mut data, dtype, big, count, true, pb.as_ref()).map_err(|e| match e {
                ReadFail::Short(got) => truncated(
                    &data_path,
                    format!("sizes say {shape} ({}) but the data ended after {}", raw::human_bytes(bytes), raw::human_bytes(got)),
                ),
                ReadFail::Io(e) => raw::io_err(&data_path, e),
            })?
        }
        Encoding::Gzip => {
            let compressed = data_len.saturating_sub(pos);
            let want = bytes.saturating_add(byte_skip as u64);
            if want > compressed.saturating_mul(raw::DEFLATE_MAX_RATIO) {
                return Err(truncated(
                    &data_path,
                    format!(
                        "sizes say {shape} ({}), more than {} of gzip data can hold",
                        raw::human_bytes(bytes),
                        raw::human_bytes(compressed)
                    ),
                ));
            }
            let gz_err = |e: std::io::Error| VolumeError::Gzip { path: data_path.clone(), detail: e.to_string() };
            let mut gz = MultiGzDecoder::new(data);
            let skipped = raw::skip(&mut gz, byte_skip as u64).map_err(gz_err)?;
            if skipped < byte_skip as u64 {
                return Err(truncated(&data_path, format!("byte skip {byte_skip} goes past the end of the decompressed data")));
            }
            let v = raw::read_voxels(&mut gz, dtype, big, count, false, pb.as_ref()).map_err(|e| match e {
                ReadFail::Short(got) => truncated(
                    &data_path,
                    format!("sizes say {shape} ({}) but the gzip stream ended after {}", raw::human_bytes(bytes), raw::human_bytes(got)),
                ),
                ReadFail::Io(e) => gz_err(e),
            })?;
            // Read a bounded tail so the gzip checksum is verified.
            let mut tail = [0u8; 8192];
            let mut drained = 0usize;
            loop {
                match gz.read(&mut tail) {
                    Ok(0) => break,
                    Ok(n) => {
                        drained += n;
                        if drained > (1 << 24) {
                            break;
                        }
                    }
                    Err(e) => return Err(gz_err(e)),
                }
            }
            v
        }
        Encoding::Ascii => read_ascii(&data_path, &mut data, data_len.saturating_sub(pos), byte_skip as u64, dtype, count, &shape)?,
    };
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }

    let kind_hint = guess_hint(&voxels, 1.0, 0.0);
    Ok(Volume {
        source: path.to_path_buf(),
        dims: [dims[0] as usize, dims[1] as usize, dims[2] as usize],
        frames: frames as usize,
        spacing,
        affine,
        voxels,
        slope: 1.0,
        intercept: 0.0,
        kind_hint,
        notices: Vec::new(),
        range_cache: Default::default(),
    })
}

fn read_ascii<R: Read>(
    path: &Path,
    r: &mut R,
    remaining: u64,
    byte_skip: u64,
    dtype: DType,
    count: usize,
    shape: &str,
) -> Result<Voxels, VolumeError> {
    // Each value needs at least 2 bytes ("0 "); refuse early if it cannot fit.
    let min_len = (count as u64).saturating_mul(2).saturating_sub(1).saturating_add(byte_skip);
    if remaining < min_len {
        return Err(truncated(
            path,
            format!("sizes say {shape} ({count} ascii values) but only {} of text follow", raw::human_bytes(remaining)),
        ));
    }
    raw::skip(r, byte_skip).map_err(|e| raw::io_err(path, e))?;
    let mut text = String::new();
    r.take(remaining).read_to_string(&mut text).map_err(|e| bad(path, format!("ascii data is not text: {e}")))?;
    let mut toks = text.split(|c: char| c.is_ascii_whitespace() || c == ',').filter(|t| !t.is_empty());
    let mut next = |i: usize| -> Result<f64, VolumeError> {
        let t =
            toks.next().ok_or_else(|| truncated(path, format!("sizes say {shape} ({count} values) but the ascii data has only {i}")))?;
        t.parse::<f64>().map_err(|_| bad(path, format!("ascii value {i} \"{t}\" is not a number")))
    };
    macro_rules! ints {
        ($t:ty, $variant:ident) => {{
            let mut v: Vec<$t> = Vec::new();
            for i in 0..count {
                let x = next(i)?;
                if x.fract() != 0.0 || x < <$t>::MIN as f64 || x > <$t>::MAX as f64 {
                    return Err(bad(path, format!("ascii value {i} ({x}) does not fit {}", dtype.name())));
                }
                v.push(x as $t);
            }
            Voxels::$variant(v)
        }};
    }
    Ok(match dtype {
        DType::U8 => ints!(u8, U8),
        DType::I8 => ints!(i8, I8),
        DType::U16 => ints!(u16, U16),
        DType::I16 => ints!(i16, I16),
        DType::U32 => ints!(u32, U32),
        DType::I32 => ints!(i32, I32),
        DType::F32 => {
            let mut v = Vec::new();
            for i in 0..count {
                v.push(next(i)? as f32);
            }
            Voxels::F32(v)
        }
        DType::F64 => {
            let mut v = Vec::new();
            for i in 0..count {
                v.push(next(i)?);
            }
            Voxels::F64(v)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vectors() {
        let v = parse_vectors("(1,0,0) none ( 0.5 , -2e-1,3)").unwrap();
        assert_eq!(v, vec![Some(vec![1.0, 0.0, 0.0]), None, Some(vec![0.5, -0.2, 3.0])]);
        assert!(parse_vectors("(1,0,0").is_err());
        assert!(parse_vectors("(1,x,0)").is_err());
        assert!(parse_vectors("1 0 0").is_err());
    }

    #[test]
    fn types_and_spaces() {
        let p = Path::new("t.nrrd");
        assert_eq!(parse_type(p, "unsigned  short INT").unwrap(), DType::U16);
        assert_eq!(parse_type(p, "uint8_t").unwrap(), DType::U8);
        assert!(matches!(parse_type(p, "long long"), Err(VolumeError::UnsupportedDatatype { .. })));
        assert_eq!(space_flip(p, "LPS").unwrap(), [-1.0, -1.0, 1.0]);
        assert_eq!(space_flip(p, "right-anterior-superior").unwrap(), [1.0; 3]);
        assert!(space_flip(p, "left-posterior-superior-time").is_err());
    }
}

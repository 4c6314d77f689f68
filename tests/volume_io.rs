//! Integration tests for `volgraph::volume`: real sample files under `data/`
//! (expected numbers are literals taken from nibabel 5.5.0 / pydicom 3.0.2,
//! see each comment), broken files generated in temp dirs, and property tests
//! that random or mutated input never panics nor allocates what a header claims.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::fs;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use glam::{DMat4, DVec4};
use proptest::prelude::*;
use volgraph::volume::{self, ModalityHint, Volume, VolumeError, Voxels};

// ---------------------------------------------------------------------------
// Allocation tracking: the largest single allocation made on this thread.
// Used to prove that lying headers do not make the loader allocate their size.

struct Tracking;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) {
    let _ = LARGEST.try_with(|m| {
        if size > m.get() {
            m.set(size)
        }
    });
}

unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Tracking = Tracking;

/// Run `f` and return its result with the largest allocation it made.
fn largest_alloc<T>(f: impl FnOnce() -> T) -> (T, usize) {
    LARGEST.with(|m| m.set(0));
    let r = f();
    (r, LARGEST.with(|m| m.get()))
}

const MIB: usize = 1 << 20;

// ---------------------------------------------------------------------------
// Helpers

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(rel)
}

fn load(rel: &str) -> Volume {
    let p = data(rel);
    volume::load(&p).unwrap_or_else(|e| panic!("loading {}: {e}", p.display()))
}

fn gunzip(p: &Path) -> Vec<u8> {
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(fs::File::open(p).unwrap()).read_to_end(&mut out).unwrap();
    out
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

/// Rows of the 3×4 upper part of an affine, as nibabel prints `img.affine`.
fn rows(m: &DMat4) -> [[f64; 4]; 3] {
    let r = |i: usize| {
        let v = m.row(i);
        [v.x, v.y, v.z, v.w]
    };
    [r(0), r(1), r(2)]
}

fn assert_affine(got: &DMat4, want: [[f64; 4]; 3], tol: f64) {
    let g = rows(got);
    for i in 0..3 {
        for j in 0..4 {
            assert!((g[i][j] - want[i][j]).abs() <= tol, "affine[{i}][{j}] = {} but expected {} (got rows {g:?})", g[i][j], want[i][j]);
        }
    }
    assert_eq!(got.row(3), DVec4::new(0.0, 0.0, 0.0, 1.0));
}

fn assert_close(got: f64, want: f64, tol: f64, what: &str) {
    assert!((got - want).abs() <= tol, "{what}: got {got}, expected {want} (tol {tol})");
}

fn sum_all(v: &Volume) -> f64 {
    (0..v.frames).map(|t| v.frame_f32(t).iter().map(|&x| x as f64).sum::<f64>()).sum()
}

/// Load `p`, expect an error, and check that its message names the file.
fn load_err(p: &Path) -> VolumeError {
    match volume::load(p) {
        Ok(v) => panic!("{} loaded ({:?}) but should fail", p.display(), v.dims),
        Err(e) => {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            let msg = e.to_string();
            assert!(msg.contains(&name), "error message {msg:?} does not name {name}");
            e
        }
    }
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    fs::write(&p, bytes).unwrap();
    p
}

fn put_i16(b: &mut [u8], off: usize, v: i16, big: bool) {
    let x = if big { v.to_be_bytes() } else { v.to_le_bytes() };
    b[off..off + 2].copy_from_slice(&x);
}

fn put_f32(b: &mut [u8], off: usize, v: f32, big: bool) {
    let x = if big { v.to_be_bytes() } else { v.to_le_bytes() };
    b[off..off + 4].copy_from_slice(&x);
}

/// Deterministic incompressible bytes (xorshift).
fn noise(n: usize) -> Vec<u8> {
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect()
}

/// `standard.nii.gz` decompressed: 4×5×7 uint8, little endian, vox_offset 352.
fn standard_nii() -> Vec<u8> {
    gunzip(&data("nibabel/standard.nii.gz"))
}

// ---------------------------------------------------------------------------
// Real files: NIfTI

#[test]
fn mni_templates_geometry_and_values() {
    // nibabel: shape (197, 233, 189) uint8, img.affine rows
    // [[1,0,0,-98],[0,1,0,-134],[0,0,1,-72]]; get_fdata() min 0, max 255;
    // sums and voxel values from get_fdata().
    let cases = [
        ("mni_icbm152_t1.nii.gz", 198.0, 219.0, 333468829.0),
        ("mni_icbm152_gm.nii.gz", 126.0, 1.0, 257090788.0),
        ("mni_icbm152_wm.nii.gz", 124.0, 253.0, 170935158.0),
    ];
    for (name, centre, other, sum) in cases {
        let v = load(name);
        assert_eq!(v.dims, [197, 233, 189], "{name}");
        assert_eq!(v.frames, 1);
        assert_eq!(v.voxel_count(), 197 * 233 * 189);
        assert!(matches!(v.voxels, Voxels::U8(_)), "{name}: {:?}", v.voxels);
        assert_eq!(v.spacing, [1.0, 1.0, 1.0]);
        assert_affine(&v.affine, [[1.0, 0.0, 0.0, -98.0], [0.0, 1.0, 0.0, -134.0], [0.0, 0.0, 1.0, -72.0]], 0.0);
        assert_eq!((v.slope, v.intercept), (1.0, 0.0));
        assert_eq!(v.value_range(), (0.0, 255.0));
        assert_eq!(v.value(98, 116, 94, 0), centre, "{name}");
        assert_eq!(v.value(60, 100, 80, 0), other, "{name}");
        assert_eq!(sum_all(&v), sum, "{name}");
        // 225+ distinct values: not a label map.
        assert_eq!(v.kind_hint, ModalityHint::Unknown, "{name}");
    }
}

#[test]
fn anatomical_big_endian_int16() {
    // nibabel: header.endianness '>', shape (33, 41, 25) >i2,
    // img.affine rows [[-2,0,0,32],[0,2,0,-40],[0,0,2,-16]],
    // get_fdata() min -610, max 30393, sum 284166082.
    let v = load("nibabel/anatomical.nii");
    assert_eq!(v.dims, [33, 41, 25]);
    assert!(matches!(v.voxels, Voxels::I16(_)));
    assert_eq!(v.spacing, [2.0, 2.0, 2.0]);
    assert_affine(&v.affine, [[-2.0, 0.0, 0.0, 32.0], [0.0, 2.0, 0.0, -40.0], [0.0, 0.0, 2.0, -16.0]], 0.0);
    assert_eq!(v.value_range(), (-610.0, 30393.0));
    assert_eq!(v.value(0, 0, 0, 0), 10712.0);
    assert_eq!(v.value(16, 20, 12, 0), 11881.0);
    assert_eq!(v.value(32, 40, 24, 0), 2971.0);
    assert_eq!(v.value(5, 7, 2, 0), 7085.0);
    assert_eq!(sum_all(&v), 284166082.0);
    // world_to_voxel inverts the affine: voxel (32,40,24) is at world (-32,40,32).
    let w = v.affine * DVec4::new(32.0, 40.0, 24.0, 1.0);
    assert_eq!(w, DVec4::new(-32.0, 40.0, 32.0, 1.0));
    let back = v.world_to_voxel() * w;
    assert!((back - DVec4::new(32.0, 40.0, 24.0, 1.0)).length() < 1e-12);
}

#[test]
fn functional_scaled_4d() {
    // nibabel: shape (17, 21, 3, 20) int16, dataobj.slope 0.07540696859359741,
    // dataobj.inter 3100.76171875; img.affine rows [[-4,0,0,32],[0,4,0,-40],[0,0,8,0]];
    // get_fdata(): min 629.826171875, max 5571.621858656406, sum 77913290.36292362,
    // [0,0,0,0] 4004.137202501297, [8,10,1,19] 3910.858782351017 (stored 10743),
    // frame 0 min/max 762.5424365997314 / 5538.065757632256.
    let v = load("nibabel/functional.nii");
    assert_eq!(v.dims, [17, 21, 3]);
    assert_eq!(v.frames, 20);
    assert_eq!(v.voxels.len(), 17 * 21 * 3 * 20);
    assert_eq!(v.spacing, [4.0, 4.0, 8.0]);
    assert_affine(&v.affine, [[-4.0, 0.0, 0.0, 32.0], [0.0, 4.0, 0.0, -40.0], [0.0, 0.0, 8.0, 0.0]], 0.0);
    assert_eq!(v.slope, 0.07540696859359741);
    assert_eq!(v.intercept, 3100.76171875);
    let Voxels::I16(raw) = &v.voxels else { panic!("{:?}", v.voxels) };
    assert_eq!(raw[8 + 17 * (10 + 21 * (1 + 3 * 19))], 10743);
    assert_close(v.value(0, 0, 0, 0) as f64, 4004.137202501297, 1e-3, "[0,0,0,0]");
    assert_close(v.value(8, 10, 1, 19) as f64, 3910.858782351017, 1e-3, "[8,10,1,19]");
    let (lo, hi) = v.value_range();
    assert_close(lo as f64, 629.826171875, 1e-3, "min");
    assert_close(hi as f64, 5571.621858656406, 1e-3, "max");
    let f0 = v.frame_f32(0);
    let lo0 = f0.iter().copied().fold(f32::INFINITY, f32::min);
    let hi0 = f0.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    assert_close(lo0 as f64, 762.5424365997314, 1e-3, "frame 0 min");
    assert_close(hi0 as f64, 5538.065757632256, 1e-3, "frame 0 max");
    assert_close(sum_all(&v), 77913290.36292362, 1.0, "sum");
    assert_eq!(v.kind_hint, ModalityHint::Unknown);
}

// nibabel img.affine of example_nifti2.nii.gz and example4d.nii.gz (same sform).
const EXAMPLE4D_SFORM: [[f64; 4]; 3] = [
    [-2.0, 6.714715653593746e-19, 9.081024511081715e-18, 117.8551025390625],
    [-6.714715653593746e-19, 1.9737114906311035, -0.35552823543548584, -35.72294235229492],
    [8.25548088896093e-18, 0.3232076168060303, 2.171081781387329, -7.248798370361328],
];

#[test]
fn nifti2_oblique_4d() {
    // nibabel: Nifti2Image, shape (32, 20, 12, 2) int16, affine EXAMPLE4D_SFORM,
    // column norms 2.0, 2.0000000529526707, 2.1999991881052705;
    // get_fdata() min 46, max 757, sum 6926802; [16,10,6,0] 265, [16,10,6,1] 266, [31,19,11,1] 457.
    let v = load("nibabel/example_nifti2.nii.gz");
    assert_eq!(v.dims, [32, 20, 12]);
    assert_eq!(v.frames, 2);
    assert_affine(&v.affine, EXAMPLE4D_SFORM, 1e-12);
    assert_close(v.spacing[0] as f64, 2.0, 1e-6, "spacing x");
    assert_close(v.spacing[1] as f64, 2.0000000529526707, 1e-6, "spacing y");
    assert_close(v.spacing[2] as f64, 2.1999991881052705, 1e-6, "spacing z");
    assert_eq!(v.value_range(), (46.0, 757.0));
    assert_eq!(v.value(16, 10, 6, 0), 265.0);
    assert_eq!(v.value(16, 10, 6, 1), 266.0);
    assert_eq!(v.value(31, 19, 11, 1), 457.0);
    assert_eq!(sum_all(&v), 6926802.0);
}

#[test]
fn example4d_frames() {
    // nibabel: shape (128, 96, 24, 2) int16, affine EXAMPLE4D_SFORM; get_fdata()
    // min 0, max 1162, sum 101985356; [64,48,12,0] 265, [64,48,12,1] 266.
    let v = load("nibabel/example4d.nii.gz");
    assert_eq!(v.dims, [128, 96, 24]);
    assert_eq!(v.frames, 2);
    assert_eq!(v.frame_f32(1).len(), 128 * 96 * 24);
    assert_affine(&v.affine, EXAMPLE4D_SFORM, 1e-12);
    assert_eq!(v.value_range(), (0.0, 1162.0));
    assert_eq!(v.value(64, 48, 12, 0), 265.0);
    assert_eq!(v.value(64, 48, 12, 1), 266.0);
    assert_eq!(sum_all(&v), 101985356.0);
}

#[test]
fn standard_uint8_is_label_like() {
    // nibabel: shape (4, 5, 7) uint8, affine diag(1, 3, 2), 2 distinct values (0, 255),
    // [1,2,1] 255, [2,3,4] 0, sum 7650.
    let v = load("nibabel/standard.nii.gz");
    assert_eq!(v.dims, [4, 5, 7]);
    assert_eq!(v.spacing, [1.0, 3.0, 2.0]);
    assert_affine(&v.affine, [[1.0, 0.0, 0.0, 0.0], [0.0, 3.0, 0.0, 0.0], [0.0, 0.0, 2.0, 0.0]], 0.0);
    assert_eq!(v.value(1, 2, 1, 0), 255.0);
    assert_eq!(v.value(2, 3, 4, 0), 0.0);
    assert_eq!(sum_all(&v), 7650.0);
    assert_eq!(v.kind_hint, ModalityHint::Label);
}

#[test]
fn qform_used_when_sform_code_is_zero() {
    let dir = tempfile::tempdir().unwrap();
    // NIfTI-1: example4d with sform_code (offset 254) = 0. Expected = nibabel get_qform().
    let mut b = gunzip(&data("nibabel/example4d.nii.gz"));
    put_i16(&mut b, 254, 0, false);
    let v = volume::load(&write(dir.path(), "q1.nii", &b)).unwrap();
    assert_affine(
        &v.affine,
        [
            [-2.0, 7.754818083349146e-26, -6.938240866840628e-27, 117.8551025390625],
            [7.754818083349146e-26, 1.9737114380100416, -0.3555282251099068, -35.72294235229492],
            [6.307494294641728e-27, 0.3232076104740321, 2.1710816877290404, -7.248798370361328],
        ],
        1e-6,
    );
    // NIfTI-2: example_nifti2 with sform_code (i32 at offset 348) = 0.
    let mut b = gunzip(&data("nibabel/example_nifti2.nii.gz"));
    b[348..352].copy_from_slice(&0i32.to_le_bytes());
    let v = volume::load(&write(dir.path(), "q2.nii", &b)).unwrap();
    assert_affine(
        &v.affine,
        [
            [-1.999999995978187, 1.0282396754185892e-05, 0.00013905980362440367, 117.8551025390625],
            [-1.0282396754185892e-05, 1.9737114380364735, -0.3555282247524397, -35.72294235229492],
            [0.00012641805535562603, 0.32320761014906196, 2.1710816833341227, -7.248798370361328],
        ],
        1e-9,
    );
}

#[test]
fn pixdim_fallback_without_sform_or_qform() {
    // anatomical.nii (big endian) with qform_code = sform_code = 0:
    // the standard's method 1, diag(pixdim[1..4]) = diag(2, 2, 2), origin 0.
    let dir = tempfile::tempdir().unwrap();
    let mut b = fs::read(data("nibabel/anatomical.nii")).unwrap();
    put_i16(&mut b, 252, 0, true);
    put_i16(&mut b, 254, 0, true);
    let v = volume::load(&write(dir.path(), "nocode.nii", &b)).unwrap();
    assert_affine(&v.affine, [[2.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0, 0.0], [0.0, 0.0, 2.0, 0.0]], 0.0);
    assert_eq!(v.value(32, 40, 24, 0), 2971.0);
}

#[test]
fn vox_offset_gap_pairs_and_dim5() {
    let dir = tempfile::tempdir().unwrap();
    let orig = standard_nii();
    let want = load("nibabel/standard.nii.gz").voxels;

    // A 672-byte gap of garbage after the header, vox_offset = 1024.
    let mut b = orig[..352].to_vec();
    b.resize(1024, 0xAB);
    b.extend_from_slice(&orig[352..]);
    put_f32(&mut b, 108, 1024.0, false);
    assert_eq!(volume::load(&write(dir.path(), "gap.nii", &b)).unwrap().voxels, want);
    // Same, gzipped.
    assert_eq!(volume::load(&write(dir.path(), "gap.nii.gz", &gzip(&b))).unwrap().voxels, want);

    // vox_offset 0 in a single file means right after the header (352).
    let mut b = orig.clone();
    put_f32(&mut b, 108, 0.0, false);
    assert_eq!(volume::load(&write(dir.path(), "zero_off.nii", &b)).unwrap().voxels, want);

    // .hdr/.img pair: magic "ni1", vox_offset 0 into the .img; load by either name.
    let mut h = orig[..348].to_vec();
    h[344..348].copy_from_slice(b"ni1\0");
    put_f32(&mut h, 108, 0.0, false);
    write(dir.path(), "pair.hdr", &h);
    let img = write(dir.path(), "pair.img", &orig[352..]);
    assert_eq!(volume::load(&dir.path().join("pair.hdr")).unwrap().voxels, want);
    assert_eq!(volume::load(&img).unwrap().voxels, want);

    // dim[0] = 5 with singleton dim[4] and dim[5]: still one frame.
    let mut b = orig.clone();
    put_i16(&mut b, 40, 5, false);
    put_i16(&mut b, 48, 1, false);
    put_i16(&mut b, 50, 1, false);
    let v = volume::load(&write(dir.path(), "dim5.nii", &b)).unwrap();
    assert_eq!((v.dims, v.frames), ([4, 5, 7], 1));

    // Misnamed: plain bytes called .nii.gz are still read (gzip is sniffed).
    assert_eq!(volume::load(&write(dir.path(), "plain.nii.gz", &orig)).unwrap().voxels, want);
}

// ---------------------------------------------------------------------------
// Real files: DICOM

const CT2: [&str; 4] = ["17106", "17136", "17166", "17196"];

/// Copy CT2 slices into `dir` under reversed names (so name order ≠ position order).
fn copy_ct2(dir: &Path, which: &[&str], ext: &str) -> Vec<PathBuf> {
    which
        .iter()
        .enumerate()
        .map(|(n, s)| {
            let to = dir.join(format!("slice{}{ext}", 9 - n));
            fs::copy(data(&format!("dicom/ct2/{s}")), &to).unwrap();
            to
        })
        .collect()
}

fn set_ipp(file: &Path, ipp: &str) {
    use dicom_dictionary_std::tags;
    let mut obj = dicom_object::open_file(file).unwrap();
    let vr = obj.element(tags::IMAGE_POSITION_PATIENT).unwrap().vr();
    obj.put_str(tags::IMAGE_POSITION_PATIENT, vr, ipp);
    obj.write_to_file(file).unwrap();
}

#[test]
fn dicom_ct2_as_shipped_is_uneven_and_refused() {
    // pydicom: ImagePositionPatient z of 17106/17136/17166/17196 =
    // -99.480003, 103.019997, 104.269997, 105.519997 → gaps 202.5, 1.25, 1.25 mm.
    let p = data("dicom/ct2");
    // The 202.5 mm gap is ~161 missing slices at the median spacing 1.25 mm.
    let e = load_err(&p);
    assert!(matches!(e, VolumeError::UnevenSpacing { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains("slices missing") && msg.contains("202.500 mm gap") && msg.contains("1.250 mm"), "{msg}");
    assert!(msg.contains("slice 1 of 4 (17106") && msg.contains("slice 2 of 4 (17136") && msg.contains("about 161"), "{msg}");
}

#[test]
fn dicom_three_contiguous_slices() {
    // pydicom on 17136, 17166, 17196: Rows = Columns = 16, PixelSpacing 0.488281,
    // IOP [1,0,0,0,1,0], IPP (-125, -128.100006, z) with z = 103.019997, 104.269997,
    // 105.519997; RescaleSlope 1, RescaleIntercept -1024; pixel_array + intercept:
    // 17136 min 77 max 1360 [row 3, col 5] 567; 17166 max 1489; 17196 [15,15] 1214, [0,0] 622.
    let dir = tempfile::tempdir().unwrap();
    copy_ct2(dir.path(), &CT2[1..], "");
    let v = volume::load(dir.path()).unwrap();
    assert_eq!(v.source, dir.path());
    assert_eq!(v.dims, [16, 16, 3]);
    assert_eq!(v.frames, 1);
    assert!(matches!(v.voxels, Voxels::I16(_)));
    assert_eq!((v.slope, v.intercept), (1.0, -1024.0));
    assert_eq!(v.kind_hint, ModalityHint::Ct);
    assert_eq!(v.value_range(), (77.0, 1489.0));
    // Sorted by position: k = 0 is 17136, k = 2 is 17196; i = column, j = row.
    assert_eq!(v.value(5, 3, 0, 0), 567.0);
    assert_eq!(v.value(15, 15, 2, 0), 1214.0);
    assert_eq!(v.value(0, 0, 2, 0), 622.0);
    // LPS → RAS: x and y negated.
    assert_affine(&v.affine, [[-0.488281, 0.0, 0.0, 125.0], [0.0, -0.488281, 0.0, 128.100006], [0.0, 0.0, 1.25, 103.019997]], 1e-5);
    assert_close(v.spacing[2] as f64, 1.25, 1e-5, "slice spacing");
}

#[test]
fn dicom_four_slices_sorted_after_repair() {
    // 17106 moved from z = -99.480003 to 101.769997 (1.25 mm below 17136).
    // pydicom HU: 17106 min -981, [row 3, col 5] -780, [0,0] 76; overall max 1489.
    let dir = tempfile::tempdir().unwrap();
    let files = copy_ct2(dir.path(), &CT2, ".dcm");
    set_ipp(&files[0], "-125.000000\\-128.100006\\101.769997");
    let v = volume::load(dir.path()).unwrap();
    assert_eq!(v.dims, [16, 16, 4]);
    assert_eq!(v.value_range(), (-981.0, 1489.0));
    assert_eq!(v.value(5, 3, 0, 0), -780.0);
    assert_eq!(v.value(0, 0, 0, 0), 76.0);
    assert_eq!(v.value(5, 3, 1, 0), 567.0);
    assert_eq!(v.value(15, 15, 3, 0), 1214.0);
    assert_close(v.affine.col(3).z, 101.769997, 1e-6, "origin z");
    // A single .dcm loads its series from its folder.
    let one = volume::load(&files[2]).unwrap();
    assert_eq!(one.dims, [16, 16, 4]);
    assert_eq!(one.voxels, v.voxels);
}

#[test]
fn dicom_synthetic_uneven_spacing_is_resampled() {
    let dir = tempfile::tempdir().unwrap();
    let files = copy_ct2(dir.path(), &CT2[1..], "");
    let regular = volume::load(dir.path()).unwrap();
    // 103.02, 104.27, 106.02 → gaps 1.25 and 1.75 mm: beyond what 6 decimals
    // explain, so resampled at the mean spacing 1.5 mm: planes at 103.02,
    // 104.52, 106.02; the middle one is 1/7 of the way from 104.27 to 106.02.
    set_ipp(&files[2], "-125.000000\\-128.100006\\106.019997");
    let v = volume::load(dir.path()).unwrap();
    assert_eq!(v.dims, [16, 16, 3]);
    assert_close(v.spacing[2] as f64, 1.5, 1e-6, "mean spacing");
    assert_close(v.affine.col(3).z, 103.019997, 1e-6, "origin z");
    for (i, j) in [(5, 3), (0, 0), (15, 15), (7, 11)] {
        let (a, b) = (regular.value(i, j, 1, 0), regular.value(i, j, 2, 0));
        assert_eq!(v.value(i, j, 0, 0), regular.value(i, j, 0, 0), "first plane is the first slice");
        assert_close(v.value(i, j, 1, 0) as f64, (6.0 * a as f64 + b as f64) / 7.0, 1e-3, "middle plane");
        assert_eq!(v.value(i, j, 2, 0), b, "last plane is the last slice");
    }
    assert_eq!(v.notices.len(), 1, "{:?}", v.notices);
    let note = &v.notices[0];
    for part in [
        "uneven slice spacing 1.250–1.750 mm",
        "resampled",
        "mean spacing 1.5000 mm",
        "largest deviation of a slice from a regular stack along the normal 0.250 mm",
    ] {
        assert!(note.contains(part), "{part:?} not in {note}");
    }
}

#[test]
fn dicom_irregular_stack_resampled_linearly() {
    // Axial slices at z = 0, 2, 4, 6.8, 8.8, 11.3, 13.3 whose values are
    // 100·z + i: linear along z, so resampling at the mean spacing 13.3/6
    // must give exactly 100·z(plane) + i.
    let dir = tempfile::tempdir().unwrap();
    let s = Series::new(dir.path(), "2.25.1008", "MR", [1.0, 0.0, 0.0, 0.0, 1.0, 0.0], [1.0, 1.0], 3, 2);
    let z = [0.0, 2.0, 4.0, 6.8, 8.8, 11.3, 13.3];
    for (k, z) in z.iter().enumerate() {
        let pixels: Vec<i16> = (0..6).map(|i| (100.0 * z) as i16 + (i % 3) as i16).collect();
        s.write(&format!("z{k}"), k as i32 + 1, &ds(&[0.0, 0.0, *z], 2), &pixels);
    }
    let v = volume::load(dir.path()).unwrap();
    let step = 13.3 / 6.0;
    assert_eq!(v.dims, [3, 2, 7]);
    assert_close(v.spacing[2] as f64, step, 1e-6, "mean spacing");
    for k in 0..7 {
        for i in 0..3 {
            assert_close(v.value(i, 1, k, 0) as f64, 100.0 * step * k as f64 + i as f64, 1e-3, &format!("voxel ({i}, 1, {k})"));
        }
    }
    // Largest deviation: z = 4 vs the plane at 2 × 13.3/6 = 4.433.
    let note = v.notices.join("\n");
    assert!(note.contains("2.25.1008") && note.contains("uneven") && note.contains("along the normal 0.433 mm"), "{note}");
}

#[test]
fn dicom_label_series_resampled_nearest() {
    // SEG slices at z = 0, 1, 2.5 holding labels 1, 2, 3: the middle plane
    // (z = 1.25) is 1/6 of the way from label 2 to label 3, so it is 2 (a
    // linear blend would be 2.167, no label at all).
    let dir = tempfile::tempdir().unwrap();
    let s = Series::new(dir.path(), "2.25.1011", "SEG", [1.0, 0.0, 0.0, 0.0, 1.0, 0.0], [1.0, 1.0], 2, 2);
    for (k, z) in [0.0, 1.0, 2.5].iter().enumerate() {
        s.write(&format!("l{k}"), k as i32 + 1, &ds(&[0.0, 0.0, *z], 1), &[k as i16 + 1; 4]);
    }
    let v = volume::load(dir.path()).unwrap();
    assert_eq!(v.kind_hint, ModalityHint::Label);
    assert_eq!((v.value(0, 0, 0, 0), v.value(1, 1, 1, 0), v.value(0, 1, 2, 0)), (1.0, 2.0, 3.0));
    assert!(v.notices[0].contains("resampled") && v.notices[0].contains("nearest"), "{:?}", v.notices);
}

#[test]
fn dicom_gantry_tilt_resampled_onto_the_normal() {
    // A CT stack with 15° gantry tilt: image planes tilted about x
    // (column direction (0, cos 15°, −sin 15°)), positions moving along the
    // table (z, 2 mm a slice), so each slice is offset 2 sin 15° = 0.518 mm
    // along its columns from the normal through the previous one.
    let dir = tempfile::tempdir().unwrap();
    let t = 15f64.to_radians();
    let s = Series::new(dir.path(), "2.25.1009", "CT", [1.0, 0.0, 0.0, 0.0, t.cos(), -t.sin()], [1.1, 0.9], 16, 16);
    let [row, col, normal] = s.axes();
    let p0 = glam::DVec3::new(-7.0, -8.0, 20.0);
    let (bright_k, bright_x, bright_y) = (6, 5, 9);
    let mut world = glam::DVec3::ZERO;
    for k in 0..12 {
        let p = p0 + glam::DVec3::Z * (2.0 * k as f64);
        let mut pixels = vec![100i16; 256];
        if k == 0 {
            pixels[0] = 50; // the series' minimum: what uncovered grid points get
        }
        if k == bright_k {
            pixels[bright_x + 16 * bright_y] = 2000;
            world = p + row * (0.9 * bright_x as f64) + col * (1.1 * bright_y as f64);
        }
        s.write(&format!("t{k}"), k + 1, &ds(&p.to_array(), 4), &pixels);
    }
    let v = volume::load(dir.path()).unwrap();
    // An orthogonal grid along the normal, spanning every slice's offset.
    let cols: Vec<glam::DVec3> = (0..3).map(|c| v.affine.col(c).truncate()).collect();
    assert!(cols[2].normalize().dot(ras(normal)) > 1.0 - 1e-9, "slice axis {} is not the normal {}", cols[2], ras(normal));
    assert!(cols[2].dot(cols[0]).abs() < 1e-9 && cols[2].dot(cols[1]).abs() < 1e-9, "axes not orthogonal: {cols:?}");
    assert_close(v.spacing[2] as f64, 2.0 * t.cos(), 1e-6, "spacing along the normal");
    assert_eq!((v.dims[0], v.dims[2]), (16, 12));
    assert!(v.dims[1] > 16, "grid {:?} does not cover the offsets", v.dims);
    // The bright voxel ends up at its world point (within half a voxel).
    let vals = v.frame_f32(0);
    let (max_at, &max) = vals.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap();
    let [nx, ny, _] = v.dims;
    let ijk = glam::DVec3::new((max_at % nx) as f64, ((max_at / nx) % ny) as f64, (max_at / (nx * ny)) as f64);
    let want = v.world_to_voxel().transform_point3(ras(world));
    assert!((want - ijk).abs().max_element() <= 0.5 + 1e-9, "bright voxel at {ijk}, its world point at voxel {want}");
    assert!((v.affine.transform_point3(ijk) - ras(world)).length() <= 0.5 * 1.1 + 1e-9, "world point off");
    assert!(max > 1000.0, "bright voxel spread too thin: {max}");
    // Background where a slice covers the grid, the series' minimum elsewhere:
    // the grid's first rows lie beyond the first slice, its last rows beyond
    // the last slice (offset 5.2 pixels up).
    assert_eq!(v.value(8, 8, 0, 0), 100.0);
    assert_eq!(v.value(8, 0, 0, 0), 50.0);
    assert_eq!(v.value(8, 0, 11, 0), 100.0);
    assert_eq!(v.value(8, v.dims[1] - 1, 11, 0), 50.0);
    assert_eq!(v.value(8, v.dims[1] - 1, 0, 0), 100.0);
    assert_eq!(v.value_range(), (50.0, max));
    let note = v.notices.join("\n");
    assert!(note.contains("2.25.1009") && note.contains("gantry tilt ≈ 15.0°") && note.contains("resampled"), "{note}");
    // Largest deviation: the last slice, 22 sin 15° = 5.694 mm off the normal through the first.
    assert!(note.contains("along the normal 5.694 mm"), "{note}");
}

#[test]
fn dicom_empty_and_non_dicom_folders() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty_series");
    fs::create_dir(&empty).unwrap();
    let e = load_err(&empty);
    assert!(matches!(e, VolumeError::Dicom { .. }), "{e}");

    let junk = dir.path().join("junk_series");
    fs::create_dir(&junk).unwrap();
    fs::write(junk.join("notes.txt"), b"not a DICOM file").unwrap();
    let e = load_err(&junk);
    assert!(e.to_string().contains("no DICOM"), "{e}");
}

#[test]
fn dicom_compressed_transfer_syntax_refused() {
    let dir = tempfile::tempdir().unwrap();
    let files = copy_ct2(dir.path(), &CT2[1..], "");
    // Rewrite the meta group's TransferSyntaxUID to JPEG Baseline; the data set
    // stays explicit VR little endian, which JPEG Baseline also uses.
    let orig = fs::read(&files[1]).unwrap();
    let ds_start = 132 + meta_len(&orig);
    let rebuilt = rebuild_with_ts(&orig, ds_start, "1.2.840.10008.1.2.4.50");
    fs::write(&files[1], rebuilt).unwrap();
    let e = volume::load(dir.path()).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, VolumeError::Unsupported { .. }), "{msg}");
    assert!(msg.contains("1.2.840.10008.1.2.4.50") && msg.contains("JPEG Baseline"), "{msg}");
    assert!(msg.contains(files[1].file_name().unwrap().to_str().unwrap()), "{msg}");
}

// ---------------------------------------------------------------------------
// Synthetic DICOM series, written with dicom-rs

/// A synthetic single-frame int16 series: what all its slices share.
struct Series {
    dir: PathBuf,
    uid: String,
    modality: &'static str,
    iop: [f64; 6],
    /// PixelSpacing: row spacing (between rows, along the column direction), column spacing.
    pixel_spacing: [f64; 2],
    cols: u16,
    rows: u16,
}

/// `values` as a DICOM decimal string list with `decimals` digits each.
fn ds(values: &[f64], decimals: usize) -> String {
    values.iter().map(|v| format!("{v:.decimals$}")).collect::<Vec<_>>().join("\\")
}

impl Series {
    fn new(dir: &Path, uid: &str, modality: &'static str, iop: [f64; 6], pixel_spacing: [f64; 2], cols: u16, rows: u16) -> Series {
        Series { dir: dir.to_path_buf(), uid: uid.into(), modality, iop, pixel_spacing, cols, rows }
    }

    /// Row, column and normal directions as the loader reads them (from the
    /// 6-decimal ImageOrientationPatient text, normalised).
    fn axes(&self) -> [glam::DVec3; 3] {
        let v: Vec<f64> = ds(&self.iop, 6).split('\\').map(|x| x.parse().unwrap()).collect();
        let row = glam::DVec3::new(v[0], v[1], v[2]).normalize();
        let col = glam::DVec3::new(v[3], v[4], v[5]).normalize();
        [row, col, row.cross(col).normalize()]
    }

    /// Write slice file `name` with ImagePositionPatient text `ipp` and
    /// `pixels` (cols × rows, x fastest).
    fn write(&self, name: &str, instance: i32, ipp: &str, pixels: &[i16]) -> PathBuf {
        self.write_with(name, instance, ipp, &ds(&self.iop, 6), &ds(&self.pixel_spacing, 6), pixels)
    }

    fn write_with(&self, name: &str, instance: i32, ipp: &str, iop: &str, pixel_spacing: &str, pixels: &[i16]) -> PathBuf {
        use dicom_core::{DataElement, PrimitiveValue, VR};
        use dicom_dictionary_std::tags;
        use dicom_object::{FileMetaTableBuilder, InMemDicomObject};
        assert_eq!(pixels.len(), self.cols as usize * self.rows as usize);
        let bytes: Vec<u8> = pixels.iter().flat_map(|v| v.to_le_bytes()).collect();
        let sop = format!("{}.{instance}", self.uid);
        let obj = InMemDicomObject::from_element_iter([
            DataElement::new(tags::SOP_CLASS_UID, VR::UI, "1.2.840.10008.5.1.4.1.1.2"),
            DataElement::new(tags::SOP_INSTANCE_UID, VR::UI, sop.as_str()),
            DataElement::new(tags::MODALITY, VR::CS, self.modality),
            DataElement::new(tags::SERIES_INSTANCE_UID, VR::UI, self.uid.as_str()),
            DataElement::new(tags::INSTANCE_NUMBER, VR::IS, instance.to_string().as_str()),
            DataElement::new(tags::IMAGE_POSITION_PATIENT, VR::DS, ipp),
            DataElement::new(tags::IMAGE_ORIENTATION_PATIENT, VR::DS, iop),
            DataElement::new(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16)),
            DataElement::new(tags::PHOTOMETRIC_INTERPRETATION, VR::CS, "MONOCHROME2"),
            DataElement::new(tags::ROWS, VR::US, PrimitiveValue::from(self.rows)),
            DataElement::new(tags::COLUMNS, VR::US, PrimitiveValue::from(self.cols)),
            DataElement::new(tags::PIXEL_SPACING, VR::DS, pixel_spacing),
            DataElement::new(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(16u16)),
            DataElement::new(tags::BITS_STORED, VR::US, PrimitiveValue::from(16u16)),
            DataElement::new(tags::HIGH_BIT, VR::US, PrimitiveValue::from(15u16)),
            DataElement::new(tags::PIXEL_REPRESENTATION, VR::US, PrimitiveValue::from(1u16)),
            DataElement::new(tags::RESCALE_INTERCEPT, VR::DS, "0"),
            DataElement::new(tags::RESCALE_SLOPE, VR::DS, "1"),
            DataElement::new(tags::PIXEL_DATA, VR::OW, PrimitiveValue::from(bytes)),
        ]);
        let file = obj.with_meta(FileMetaTableBuilder::new().transfer_syntax("1.2.840.10008.1.2.1")).unwrap();
        let path = self.dir.join(name);
        file.write_to_file(&path).unwrap();
        path
    }
}

/// LPS (DICOM) → RAS (volgraph world).
fn ras(p: glam::DVec3) -> glam::DVec3 {
    glam::DVec3::new(-p.x, -p.y, p.z)
}

#[test]
fn dicom_positions_rounded_to_0_1_mm_load_with_the_fitted_spacing() {
    // An oblique stack, true spacing 7/3 mm, ImagePositionPatient written to
    // 0.1 mm: spacings between stored positions vary by ±0.1 mm (> 1%).
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (10f64.to_radians(), 20f64.to_radians());
    let iop = [a.cos(), a.sin(), 0.0, -a.sin() * b.cos(), a.cos() * b.cos(), -b.sin()];
    let s = Series::new(dir.path(), "2.25.1001", "MR", iop, [0.8, 0.9], 8, 8);
    let [_, _, normal] = s.axes();
    let (n, step) = (30, 7.0 / 3.0);
    let p0 = glam::DVec3::new(-101.27, 33.333, 57.91);
    let mut stored = Vec::new();
    for k in 0..n {
        let p = p0 + normal * (step * k as f64);
        let pixels: Vec<i16> = (0..64).map(|i| (100 * k + i) as i16).collect();
        // Names in another order than positions.
        let text = ds(&p.to_array(), 1);
        stored.push(text.clone());
        s.write(&format!("im{:02}", (k * 7) % n), k as i32 + 1, &text, &pixels);
    }
    let gaps: Vec<f64> = stored
        .windows(2)
        .map(|w| {
            let p = |t: &str| glam::DVec3::from_slice(&t.split('\\').map(|x| x.parse().unwrap()).collect::<Vec<f64>>());
            (p(&w[1]) - p(&w[0])).dot(normal)
        })
        .collect();
    assert!(gaps.iter().any(|g| (g - step).abs() > 0.01 * step), "the stored positions must be uneven beyond 1%: {gaps:?}");

    let v = volume::load(dir.path()).unwrap();
    assert_eq!(v.dims, [8, 8, n]);
    assert_close(v.spacing[2] as f64, step, 1e-3, "fitted slice spacing");
    let col2 = v.affine.col(2).truncate();
    assert!((col2 - ras(normal) * step).length() < 1e-3, "slice step {col2} is not the normal × 7/3");
    assert!((v.affine.col(3).truncate() - ras(p0)).length() < 0.05, "origin {} far from {}", v.affine.col(3), ras(p0));
    for k in 0..n {
        for i in [0, 5, 63] {
            assert_eq!(v.value(i % 8, i / 8, k, 0), (100 * k + i) as f32, "voxel {i} of slice {k}");
        }
    }
    assert_eq!(v.notices.len(), 1, "{:?}", v.notices);
    let note = &v.notices[0];
    assert!(note.contains("2.25.1001") && note.contains("rounding") && note.contains("ImagePositionPatient to 0.1 mm"), "{note}");
    assert!(note.contains(&format!("spacing {:.4} mm", v.spacing[2])), "{note}");
}

#[test]
fn dicom_regular_series_unchanged() {
    // A regular oblique stack written to 6 decimals (so each position is off
    // by up to 5e-7 mm, as scanners write them): as before fitting was added,
    // the first slice is the origin, the step is (last − first)/(N − 1), the
    // voxels are as stored, nothing is noticed.
    let dir = tempfile::tempdir().unwrap();
    let t = 30f64.to_radians();
    let s = Series::new(dir.path(), "2.25.1002", "CT", [1.0, 0.0, 0.0, 0.0, t.cos(), t.sin()], [0.5, 0.75], 4, 3);
    let [row, col, normal] = s.axes();
    let p0 = glam::DVec3::new(-101.27, 33.333, 57.91);
    let mut all = Vec::new();
    let mut text = Vec::new();
    for k in 0..5 {
        let pixels: Vec<i16> = (0..12).map(|i| (i * 7 - 40 * k) as i16).collect();
        all.extend_from_slice(&pixels);
        text.push(ds(&(p0 + normal * (1.25 * k as f64)).to_array(), 6));
        s.write(&format!("s{}", 4 - k), k + 1, &text[k as usize], &pixels);
    }
    let v = volume::load(dir.path()).unwrap();
    assert_eq!(v.dims, [4, 3, 5]);
    assert_eq!(v.voxels, Voxels::I16(all));
    let parse = |t: &str| glam::DVec3::from_slice(&t.split('\\').map(|x| x.parse().unwrap()).collect::<Vec<f64>>());
    let (first, last) = (parse(&text[0]), parse(&text[4]));
    let flip = DMat4::from_diagonal(DVec4::new(-1.0, -1.0, 1.0, 1.0));
    let want =
        flip * DMat4::from_cols((row * 0.75).extend(0.0), (col * 0.5).extend(0.0), ((last - first) / 4.0).extend(0.0), first.extend(1.0));
    assert_eq!(v.affine, want, "bit for bit");
    assert!(v.notices.is_empty(), "{:?}", v.notices);
}

#[test]
fn dicom_orientation_rounding_is_no_tilt() {
    // ImageOrientationPatient written to 4 decimals (34.9° rounds 6.5e-5 rad
    // off), positions along the true normal: over 297 mm the slices drift
    // 0.019 mm in-plane from the rounded normal, 3× the 1e-3 × spacing floor
    // but explained by the orientation's precision: no tilt, not resampled.
    let dir = tempfile::tempdir().unwrap();
    let t = 34.9f64.to_radians();
    let iop = [1.0, 0.0, 0.0, 0.0, t.cos(), t.sin()];
    let s = Series::new(dir.path(), "2.25.1010", "MR", iop, [1.0, 1.0], 2, 2);
    let normal = glam::DVec3::new(1.0, 0.0, 0.0).cross(glam::DVec3::new(0.0, t.cos(), t.sin()));
    for k in 0..100 {
        let p = glam::DVec3::new(-3.0, 40.0, -12.0) + normal * (3.0 * k as f64);
        s.write_with(&format!("o{k}"), k + 1, &ds(&p.to_array(), 6), &ds(&iop, 4), "1\\1", &[k as i16; 4]);
    }
    let v = volume::load(dir.path()).unwrap();
    assert_eq!(v.dims, [2, 2, 100]);
    assert!(matches!(v.voxels, Voxels::I16(_)), "resampled: {:?}", v.notices);
    assert!(v.notices.iter().all(|n| !n.contains("tilt")), "{:?}", v.notices);
    assert_close(v.spacing[2] as f64, 3.0, 1e-3, "spacing");
}

/// An axial series of `n` 4×4 slices `spacing` mm apart; slice k holds k+1.
fn axial_series(dir: &Path, uid: &str, n: usize, spacing: f64, skip: Option<usize>) -> Series {
    let s = Series::new(dir, uid, "CT", [1.0, 0.0, 0.0, 0.0, 1.0, 0.0], [1.0, 1.0], 4, 4);
    for k in (0..n).filter(|k| Some(*k) != skip) {
        s.write(&format!("ax{k}"), k as i32 + 1, &ds(&[-8.0, -8.0, 40.0 + spacing * k as f64], 3), &[k as i16 + 1; 16]);
    }
    s
}

#[test]
fn dicom_missing_slice_refused_naming_the_gap() {
    // 10 slices 2.5 mm apart without the 5th (InstanceNumber 5, z = 50):
    // a 5 mm gap between z = 47.5 and 52.5.
    let dir = tempfile::tempdir().unwrap();
    axial_series(dir.path(), "2.25.1003", 10, 2.5, Some(4));
    let e = load_err(dir.path());
    assert!(matches!(e, VolumeError::UnevenSpacing { .. }), "{e}");
    let msg = e.to_string();
    for part in
        ["2.25.1003", "slices missing", "5.000 mm gap", "47.500 mm", "52.500 mm", "InstanceNumber 4", "InstanceNumber 6", "2.500 mm"]
    {
        assert!(msg.contains(part), "{part:?} not in {msg}");
    }
    // The same series with the slice present loads.
    let full = tempfile::tempdir().unwrap();
    axial_series(full.path(), "2.25.1003", 10, 2.5, None);
    let v = volume::load(full.path()).unwrap();
    assert_eq!(v.dims, [4, 4, 10]);
    assert_eq!(v.value(0, 0, 4, 0), 5.0);
}

#[test]
fn dicom_mixed_orientation_refused() {
    let dir = tempfile::tempdir().unwrap();
    let s = axial_series(dir.path(), "2.25.1004", 5, 2.0, Some(2));
    // Slice 3 rotated 2° about the normal.
    let (c, sn) = (2f64.to_radians().cos(), 2f64.to_radians().sin());
    let odd = s.write_with("ax2", 3, "-8.000\\-8.000\\44.000", &ds(&[c, sn, 0.0, -sn, c, 0.0], 6), "1\\1", &[3; 16]);
    let e = load_err(dir.path());
    assert!(matches!(e, VolumeError::Dicom { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains("mixed orientations") && msg.contains("2.25.1004") && msg.contains("2.000°"), "{msg}");
    assert!(msg.contains(odd.file_name().unwrap().to_str().unwrap()), "{msg}");
}

#[test]
fn dicom_inconsistent_series_refused_naming_why() {
    // Two slices at one position.
    let dir = tempfile::tempdir().unwrap();
    let s = axial_series(dir.path(), "2.25.1005", 4, 2.0, None);
    s.write("dup", 9, "-8.000\\-8.000\\44.000", &[9; 16]);
    let e = load_err(dir.path());
    assert!(matches!(e, VolumeError::UnevenSpacing { .. }), "{e}");
    assert!(e.to_string().contains("same position") && e.to_string().contains("44.000 mm"), "{e}");

    // Mixed pixel spacing.
    let dir = tempfile::tempdir().unwrap();
    let s = axial_series(dir.path(), "2.25.1006", 4, 2.0, None);
    s.write_with("ax1", 2, "-8.000\\-8.000\\42.000", &ds(&s.iop, 6), "1.0\\0.9", &[2; 16]);
    let e = load_err(dir.path());
    assert!(e.to_string().contains("mixed pixel spacing"), "{e}");

    // Mixed image sizes.
    let dir = tempfile::tempdir().unwrap();
    let s = axial_series(dir.path(), "2.25.1007", 4, 2.0, None);
    let small = Series::new(dir.path(), "2.25.1007", "CT", s.iop, [1.0, 1.0], 2, 8);
    small.write("ax1", 2, "-8.000\\-8.000\\42.000", &[2; 16]);
    let e = load_err(dir.path());
    assert!(e.to_string().contains("mixed image sizes"), "{e}");
}

/// Length of the file meta group after the 132-byte preamble + "DICM":
/// the (0002,0000) group length element is 12 bytes plus its value.
fn meta_len(f: &[u8]) -> usize {
    let v = u32::from_le_bytes([f[140], f[141], f[142], f[143]]) as usize;
    12 + v
}

/// Rebuild a file with a different TransferSyntaxUID in its meta group.
fn rebuild_with_ts(orig: &[u8], ds_start: usize, ts: &str) -> Vec<u8> {
    // Walk the explicit-VR little-endian meta elements, replacing (0002,0010).
    let mut elems: Vec<Vec<u8>> = Vec::new();
    let mut p = 132 + 12;
    while p < ds_start {
        let group = u16::from_le_bytes([orig[p], orig[p + 1]]);
        let elem = u16::from_le_bytes([orig[p + 2], orig[p + 3]]);
        let vr = &orig[p + 4..p + 6];
        let (hlen, vlen) = if matches!(vr, b"OB" | b"OW" | b"SQ" | b"UN" | b"UT") {
            (12, u32::from_le_bytes([orig[p + 8], orig[p + 9], orig[p + 10], orig[p + 11]]) as usize)
        } else {
            (8, u16::from_le_bytes([orig[p + 6], orig[p + 7]]) as usize)
        };
        assert_eq!(group, 2);
        if elem == 0x0010 {
            let mut v = ts.as_bytes().to_vec();
            if v.len() % 2 == 1 {
                v.push(0);
            }
            let mut e = vec![0x02, 0x00, 0x10, 0x00, b'U', b'I'];
            e.extend_from_slice(&(v.len() as u16).to_le_bytes());
            e.extend_from_slice(&v);
            elems.push(e);
        } else {
            elems.push(orig[p..p + hlen + vlen].to_vec());
        }
        p += hlen + vlen;
    }
    let body: Vec<u8> = elems.concat();
    let mut out = orig[..132].to_vec();
    out.extend_from_slice(&[0x02, 0x00, 0x00, 0x00, b'U', b'L', 4, 0]);
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&body);
    out.extend_from_slice(&orig[ds_start..]);
    out
}

// ---------------------------------------------------------------------------
// Real files: NRRD

#[test]
fn nrrd_attached_gzip_lps_matches_source() {
    // small.nrrd was made from anatomical.nii by data/nrrd/make_nrrd.py with
    // LPS space directions; after LPS→RAS it must equal the NIfTI exactly.
    let n = load("nrrd/small.nrrd");
    let src = load("nibabel/anatomical.nii");
    assert_eq!(n.dims, [33, 41, 25]);
    assert_eq!(n.frames, 1);
    assert_eq!(n.voxels, src.voxels);
    assert_eq!(n.spacing, [2.0, 2.0, 2.0]);
    assert_affine(&n.affine, [[-2.0, 0.0, 0.0, 32.0], [0.0, 2.0, 0.0, -40.0], [0.0, 0.0, 2.0, -16.0]], 0.0);
    assert_eq!(n.value_range(), (-610.0, 30393.0));
}

#[test]
fn nrrd_detached_raw_big_endian_4d_matches_source() {
    // detached.nhdr + detached.raw from example_nifti2.nii.gz (RAS, big endian, 4th axis none).
    let n = load("nrrd/detached.nhdr");
    let src = load("nibabel/example_nifti2.nii.gz");
    assert_eq!(n.dims, [32, 20, 12]);
    assert_eq!(n.frames, 2);
    assert_eq!(n.voxels, src.voxels);
    assert_affine(&n.affine, EXAMPLE4D_SFORM, 0.0);
}

fn nrrd_text(fields: &[&str]) -> String {
    let mut s = String::from("NRRD0004\n");
    for f in fields {
        s.push_str(f);
        s.push('\n');
    }
    s
}

#[test]
fn nrrd_ascii_spacings_and_las_variants() {
    let dir = tempfile::tempdir().unwrap();
    // ascii encoding, no space: spacings give a diagonal affine (no flip).
    let mut t = nrrd_text(&["type: float", "dimension: 3", "sizes: 2 2 2", "spacings: 0.5 0.25 3", "encoding: ascii", ""]);
    t.push_str("1 2 3 4\n5 6 7 NaN\n");
    let v = volume::load(&write(dir.path(), "ascii.nrrd", t.as_bytes())).unwrap();
    assert_eq!(v.spacing, [0.5, 0.25, 3.0]);
    assert_affine(&v.affine, [[0.5, 0.0, 0.0, 0.0], [0.0, 0.25, 0.0, 0.0], [0.0, 0.0, 3.0, 0.0]], 0.0);
    assert_eq!(v.value(1, 1, 0, 0), 4.0);
    assert_eq!(v.value_range(), (1.0, 7.0)); // NaN ignored
    assert_eq!(v.kind_hint, ModalityHint::Unknown); // float: never a label

    // LAS space, raw ushort attached with byte skip, detached via "datafile:".
    let mut b = nrrd_text(&[
        "type: unsigned short",
        "dimension: 3",
        "sizes: 2 1 1",
        "space: left-anterior-superior",
        "space directions: (1,0,0) (0,2,0) (0,0,3)",
        "space origin: (10, 20, 30)",
        "endian: little",
        "encoding: raw",
        "byte skip: 3",
        "",
    ])
    .into_bytes();
    b.extend_from_slice(&[9, 9, 9, 0x34, 0x12, 0xff, 0xff]);
    let v = volume::load(&write(dir.path(), "las.nrrd", &b)).unwrap();
    assert_eq!(v.voxels, Voxels::U16(vec![0x1234, 0xffff]));
    assert_affine(&v.affine, [[-1.0, 0.0, 0.0, -10.0], [0.0, 2.0, 0.0, 20.0], [0.0, 0.0, 3.0, 30.0]], 0.0);
    assert_eq!(v.kind_hint, ModalityHint::Label); // 2 distinct integer values

    let h = nrrd_text(&["type: uchar", "dimension: 3", "sizes: 3 1 1", "encoding: raw", "datafile: sub/d.bin"]);
    fs::create_dir(dir.path().join("sub")).unwrap();
    write(&dir.path().join("sub"), "d.bin", &[1, 2, 3]);
    let v = volume::load(&write(dir.path(), "det.nhdr", h.as_bytes())).unwrap();
    assert_eq!(v.voxels, Voxels::U8(vec![1, 2, 3]));
}

// ---------------------------------------------------------------------------
// Broken files

#[test]
fn nifti_broken_files_give_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let orig = standard_nii();

    // Empty file.
    let e = load_err(&write(d, "empty.nii", b""));
    assert!(matches!(e, VolumeError::Truncated { .. }), "{e}");
    let e = load_err(&write(d, "empty.nii.gz", b""));
    assert!(matches!(e, VolumeError::Truncated { .. }), "{e}");

    // Truncated header.
    let e = load_err(&write(d, "short_header.nii", &orig[..100]));
    assert!(matches!(e, VolumeError::Truncated { .. }), "{e}");
    let e = load_err(&write(d, "short_header.nii.gz", &gzip(&orig[..200])));
    assert!(matches!(e, VolumeError::Truncated { .. }), "{e}");

    // Truncated data (plain and gzip): the message gives the claim and what is there.
    let e = load_err(&write(d, "short_data.nii", &orig[..400]));
    let msg = e.to_string();
    assert!(matches!(e, VolumeError::Truncated { .. }), "{msg}");
    assert!(msg.contains("4×5×7 uint8") && msg.contains("vox_offset 352"), "{msg}");
    let e = load_err(&write(d, "short_data.nii.gz", &gzip(&orig[..400])));
    assert!(matches!(e, VolumeError::Truncated { .. }), "{e}");

    // Zero and negative dims.
    let mut b = orig.clone();
    put_i16(&mut b, 44, 0, false);
    let e = load_err(&write(d, "zero_dim.nii", &b));
    assert!(matches!(e, VolumeError::BadHeader { .. }) && e.to_string().contains("dim[2] = 0"), "{e}");
    let mut b = orig.clone();
    put_i16(&mut b, 46, -7, false);
    let e = load_err(&write(d, "neg_dim.nii", &b));
    assert!(e.to_string().contains("dim[3] = -7"), "{e}");
    let mut b = orig.clone();
    put_i16(&mut b, 40, 0, false);
    load_err(&write(d, "dim0_zero.nii", &b));

    // Unsupported datatype.
    let mut b = orig.clone();
    put_i16(&mut b, 70, 1536, false);
    let e = load_err(&write(d, "float128.nii", &b));
    assert!(matches!(e, VolumeError::UnsupportedDatatype { .. }), "{e}");
    assert!(e.to_string().contains("1536 (float128)"), "{e}");

    // Bad magic; random text; a PNG-like header.
    let mut b = orig.clone();
    b[344..348].copy_from_slice(b"xyz\0");
    assert!(matches!(load_err(&write(d, "magic.nii", &b)), VolumeError::BadHeader { .. }));
    let e = load_err(&write(d, "text.nii", &b"hello, this is not a volume at all".repeat(20)));
    assert!(matches!(e, VolumeError::BadHeader { .. }), "{e}");
    let e = load_err(&write(d, "picture.bin", b"\x89PNG\r\n\x1a\n0000000000000000"));
    assert!(matches!(e, VolumeError::UnknownFormat { .. }), "{e}");

    // Missing file.
    let e = load_err(&d.join("missing.nii"));
    assert!(matches!(e, VolumeError::Io { .. }), "{e}");

    // .hdr whose .img is missing.
    let mut h = orig[..348].to_vec();
    h[344..348].copy_from_slice(b"ni1\0");
    let e = volume::load(&write(d, "lonely.hdr", &h)).unwrap_err();
    assert!(e.to_string().contains("lonely.img"), "{e}");
}

#[test]
fn nifti_corrupt_gzip() {
    let dir = tempfile::tempdir().unwrap();
    let mut gz = fs::read(data("nibabel/example_nifti2.nii.gz")).unwrap();
    let mid = gz.len() / 2;
    for b in &mut gz[mid..mid + 64] {
        *b ^= 0x5a;
    }
    let e = load_err(&write(dir.path(), "corrupt.nii.gz", &gz));
    assert!(matches!(e, VolumeError::Gzip { .. } | VolumeError::Truncated { .. }), "{e}");
    // Bytes flipped in the CRC trailer: data decodes but the checksum fails.
    let mut gz = fs::read(data("nibabel/standard.nii.gz")).unwrap();
    let n = gz.len();
    gz[n - 8] ^= 0xff;
    let e = load_err(&write(dir.path(), "badcrc.nii.gz", &gz));
    assert!(matches!(e, VolumeError::Gzip { .. }), "{e}");
}

#[test]
fn lying_dims_fail_without_allocating_the_claim() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let orig = standard_nii();

    // 1024³ float32 = 4 GiB claimed (under the 2^31-sample cap) by a 492-byte file.
    let mut b = orig.clone();
    for off in [42, 44, 46] {
        put_i16(&mut b, off, 1024, false);
    }
    put_i16(&mut b, 70, 16, false);
    for (name, bytes) in [("liar.nii", b.clone()), ("liar.nii.gz", gzip(&b))] {
        let (r, big) = largest_alloc(|| volume::load(&write(d, name, &bytes)));
        let e = r.expect_err("lying dims must fail");
        assert!(matches!(e, VolumeError::Truncated { .. }), "{e}");
        assert!(e.to_string().contains(name), "{e}");
        assert!(big < 16 * MIB, "{name}: allocated {big} bytes for a lying header");
    }
    // A gzip stream big enough that the claim passes the deflate-ratio check
    // (3 MiB of incompressible bytes could expand to 3 GB) but which ends early:
    // the reader must grow its buffer as data arrives, never to the claimed 512 MiB.
    let mut b = orig[..352].to_vec();
    for off in [42, 44, 46] {
        put_i16(&mut b, off, 512, false); // 512³ float32 = 512 MiB claimed
    }
    put_i16(&mut b, 70, 16, false);
    b.extend_from_slice(&noise(3 * MIB));
    let gz = gzip(&b);
    let (r, big) = largest_alloc(|| volume::load(&write(d, "early_end.nii.gz", &gz)));
    let e = r.expect_err("stream ends early");
    assert!(matches!(e, VolumeError::Truncated { .. }), "{e}");
    assert!(big < 16 * MIB, "allocated {big} bytes for 3 MiB of data");
    let mut t = nrrd_text(&["type: float", "dimension: 3", "sizes: 512 512 512", "encoding: gzip", "endian: little", ""]).into_bytes();
    t.extend_from_slice(&gzip(&noise(3 * MIB)));
    let (r, big) = largest_alloc(|| volume::load(&write(d, "early_end.nrrd", &t)));
    let e = r.expect_err("stream ends early");
    assert!(matches!(e, VolumeError::Truncated { .. }), "{e}");
    assert!(big < 16 * MIB, "allocated {big} bytes for 3 MiB of data");

    // Beyond the sample cap: 32767³ × 32767 frames.
    let mut b = orig.clone();
    put_i16(&mut b, 40, 4, false);
    for off in [42, 44, 46, 48] {
        put_i16(&mut b, off, 32767, false);
    }
    let e = load_err(&write(d, "huge.nii", &b));
    assert!(matches!(e, VolumeError::TooLarge { .. }), "{e}");

    // NIfTI-2 with 64-bit dims that overflow.
    let mut b = gunzip(&data("nibabel/example_nifti2.nii.gz"));
    for i in 1..4 {
        b[16 + 8 * i..24 + 8 * i].copy_from_slice(&(i64::MAX / 3).to_le_bytes());
    }
    let e = load_err(&write(d, "overflow.nii", &b));
    assert!(matches!(e, VolumeError::TooLarge { .. }), "{e}");

    // NRRD raw, gzip and ascii claiming 1024³ floats.
    for enc in ["raw", "gzip", "ascii"] {
        let mut t = nrrd_text(&["type: float", "dimension: 3", "sizes: 1024 1024 1024", &format!("encoding: {enc}"), "endian: little", ""])
            .into_bytes();
        let payload = if enc == "gzip" {
            gzip(&[0u8; 4096])
        } else if enc == "ascii" {
            b"1 2 3 4\n".to_vec()
        } else {
            vec![0u8; 4096]
        };
        t.extend_from_slice(&payload);
        let name = format!("liar_{enc}.nrrd");
        let (r, big) = largest_alloc(|| volume::load(&write(d, &name, &t)));
        let e = r.expect_err("lying sizes must fail");
        assert!(matches!(e, VolumeError::Truncated { .. }), "{enc}: {e}");
        assert!(e.to_string().contains(&name), "{e}");
        assert!(big < 16 * MIB, "{enc}: allocated {big} bytes for a lying header");
    }
}

#[test]
fn nrrd_broken_files() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = ["type: short", "dimension: 3", "endian: little", "encoding: raw"];
    let with = |extra: &[&str], data: &[u8]| {
        let mut f: Vec<&str> = base.to_vec();
        f.extend_from_slice(extra);
        let mut t = nrrd_text(&f).into_bytes();
        t.push(b'\n');
        t.extend_from_slice(data);
        t
    };
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("zero_size.nrrd", with(&["sizes: 2 0 2"], &[0; 8]), "at least 1"),
        ("neg_size.nrrd", with(&["sizes: 2 -2 2"], &[0; 8]), "at least 1"),
        ("word_size.nrrd", with(&["sizes: 2 two 2"], &[0; 8]), "not an integer"),
        ("few_sizes.nrrd", with(&["sizes: 2 2"], &[0; 8]), "dimension is 3"),
        ("no_sizes.nrrd", with(&[], &[0; 8]), "sizes"),
        ("short_raw.nrrd", with(&["sizes: 2 2 2"], &[0; 10]), "(16 bytes) but only 10 bytes"),
        ("no_data.nrrd", nrrd_text(&["type: uchar", "dimension: 3", "sizes: 1 1 1", "encoding: raw"]).into_bytes(), "no \"data file\""),
        ("int64.nrrd", nrrd_text(&["type: int64", "dimension: 3", "sizes: 1 1 1", "encoding: raw", ""]).into_bytes(), "int64"),
        ("bzip.nrrd", nrrd_text(&["type: uchar", "dimension: 3", "sizes: 1 1 1", "encoding: bzip2", ""]).into_bytes(), "bzip2"),
        ("magic.nrrd", b"NRRX0004\ntype: uchar\n\n".to_vec(), "NRRD000X"),
        ("empty.nrrd", Vec::new(), "empty"),
        ("binary.nrrd", b"NRRD0004\n\xff\xfe\x00type: uchar\n\n".to_vec(), "not text"),
        ("noline.nrrd", b"NRRD0004\nthis line has no colon\n\n".to_vec(), "field: value"),
        ("vec.nrrd", with(&["sizes: 1 1 1", "space: RAS", "space directions: (1,0) (0,1,0) (0,0,1)"], &[0; 2]), "3 components"),
        ("flat.nrrd", with(&["sizes: 1 1 1", "space: RAS", "space directions: (1,0,0) (1,0,0) (0,0,1)"], &[0; 2]), "degenerate"),
        ("space.nrrd", with(&["sizes: 1 1 1", "space: right-up-forward"], &[0; 2]), "right-up-forward"),
        // Found by the nrrd fuzz target: a vector field whose text is not
        // ASCII where "none" would be (it sliced a character in half).
        ("nonascii.nrrd", with(&["sizes: 1 1 1", "space: RAS", "space origin: iF0Ш)"], &[0; 2]), "expected \"(x,y,z)\" or \"none\""),
        (
            "nonascii2.nrrd",
            with(&["sizes: 1 1 1", "space: RAS", "space directions: (1,0,0) (0,1,0) nonШ"], &[0; 2]),
            "expected \"(x,y,z)\" or \"none\"",
        ),
        (
            "gz_corrupt.nrrd",
            {
                let mut t = nrrd_text(&["type: uchar", "dimension: 3", "sizes: 64 64 64", "encoding: gzip", ""]).into_bytes();
                let mut z = gzip(&vec![7u8; 64 * 64 * 64]);
                let m = z.len() / 2;
                z[m] ^= 0xff;
                z[m + 1] ^= 0xff;
                t.extend_from_slice(&z);
                t
            },
            "",
        ),
    ];
    for (name, bytes, needle) in cases {
        let e = load_err(&write(d, name, &bytes));
        assert!(e.to_string().contains(needle), "{name}: {e}");
    }
    // Detached header whose data file is missing: names the missing file.
    let h = nrrd_text(&["type: uchar", "dimension: 3", "sizes: 1 1 1", "encoding: raw", "data file: gone.raw"]);
    let e = volume::load(&write(d, "gone.nhdr", h.as_bytes())).unwrap_err();
    assert!(matches!(e, VolumeError::Io { .. }) && e.to_string().contains("gone.raw"), "{e}");
}

// ---------------------------------------------------------------------------
// Properties: arbitrary and mutated input never panics and never allocates
// anywhere near what a lying header may claim.

fn check_no_panic(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), TestCaseError> {
    let p = write(dir, name, bytes);
    let (r, big) = largest_alloc(|| std::panic::catch_unwind(|| volume::load(&p)));
    prop_assert!(r.is_ok(), "load panicked on {name}");
    if let Ok(Err(e)) = r {
        prop_assert!(e.to_string().contains(name), "{e}");
    }
    prop_assert!(big < 64 * MIB, "allocated {big} bytes");
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn prop_random_bytes_nifti_and_nrrd(bytes in proptest::collection::vec(any::<u8>(), 0..1200)) {
        let dir = tempfile::tempdir().unwrap();
        check_no_panic(dir.path(), "r.nii", &bytes)?;
        let mut with_magic = b"NRRD0004\n".to_vec();
        with_magic.extend_from_slice(&bytes);
        check_no_panic(dir.path(), "r.nrrd", &with_magic)?;
        // A valid header size field in front of random bytes reaches the field parser.
        let mut hdr = 348i32.to_le_bytes().to_vec();
        hdr.extend_from_slice(&bytes);
        check_no_panic(dir.path(), "h.nii", &hdr)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 192, ..ProptestConfig::default() })]

    #[test]
    fn prop_mutated_real_headers(
        muts in proptest::collection::vec((0usize..600, any::<u8>()), 1..8),
        which in 0usize..3,
    ) {
        let dir = tempfile::tempdir().unwrap();
        let (name, mut bytes) = match which {
            0 => ("m.nii", standard_nii()),
            1 => ("m2.nii", gunzip(&data("nibabel/example_nifti2.nii.gz"))),
            _ => ("m.nrrd", fs::read(data("nrrd/small.nrrd")).unwrap()),
        };
        // Mutate within the header (first 348 / 540 bytes, or the NRRD text).
        let limit = match which { 0 => 352, 1 => 544, _ => 330 };
        for (pos, val) in muts {
            let i = pos % limit;
            bytes[i] = val;
        }
        check_no_panic(dir.path(), name, &bytes)?;
        // And the gzip stream of a mutated header.
        if which != 2 {
            check_no_panic(dir.path(), &format!("{name}.gz"), &gzip(&bytes))?;
        }
    }
}

#[test]
fn dicom_elements_claiming_more_than_the_file_allocate_nothing_near_the_claim() {
    // Inputs the `dicom` fuzz target found (fuzz/regressions/dicom/): slices
    // of a few kB whose elements claim gigabytes, which dicom-parser would
    // reserve before reading. Each is written as the fuzz target writes it.
    let mut seen = 0;
    for entry in fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/fuzz/regressions/dicom")).unwrap() {
        let input = fs::read(entry.unwrap().path()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        for (i, part) in volgraph::fuzzing::split_files(&input).into_iter().enumerate() {
            fs::write(dir.path().join(format!("s{i:02}.dcm")), part).unwrap();
        }
        // The lying slice is skipped (or the folder refused); either way
        // nothing near the claim is allocated.
        let (r, big) = largest_alloc(|| volume::load(dir.path()));
        if let Err(e) = &r {
            assert!(e.to_string().starts_with(&dir.path().display().to_string()), "{e}");
        }
        assert!(big < 16 * MIB, "allocated {big} bytes for a {}-byte input: {:?}", input.len(), r.err());
        seen += 1;
    }
    assert!(seen > 0);
}

// ---------------------------------------------------------------------------
// Files in memory (a browser's dropped files, bytes from another program)

/// Every volume in memory (`volume::load_from` over `InMemory`) is the volume
/// on disk: each NIfTI and NRRD sample file, a `.hdr`/`.img` pair and a
/// detached `.nhdr` with their second files among the files given. A file
/// that is not among them, a missing detached data file and a DICOM file
/// are refused naming the path.
#[test]
fn volumes_in_memory_are_the_volumes_on_disk() {
    use volume::InMemory;
    let same = |a: &Volume, b: &Volume, what: &str| {
        assert_eq!(
            (a.dims, a.frames, a.spacing, a.affine, a.slope, a.intercept, a.kind_hint),
            (b.dims, b.frames, b.spacing, b.affine, b.slope, b.intercept, b.kind_hint),
            "{what}"
        );
        assert!(a.voxels == b.voxels, "{what}: voxels differ");
        assert_eq!(a.source, b.source, "{what}");
    };
    let mut checked = 0;
    for rel in [
        "mni_icbm152_t1.nii.gz",
        "nibabel/anatomical.nii",
        "nibabel/example4d.nii.gz",
        "nibabel/example_nifti2.nii.gz",
        "nibabel/functional.nii",
        "nibabel/standard.nii.gz",
        "nrrd/small.nrrd",
        "phantoms/mni_objects.nii.gz",
    ] {
        let p = data(rel);
        let files = InMemory::one(p.clone(), std::fs::read(&p).unwrap());
        same(&volume::load_from(&files, &p).unwrap_or_else(|e| panic!("{rel} in memory: {e}")), &load(rel), rel);
        checked += 1;
    }
    assert_eq!(checked, 8);
    // A detached NRRD: header and data file, both in memory.
    let (nhdr, raw) = (data("nrrd/detached.nhdr"), data("nrrd/detached.raw"));
    let mut files = InMemory::one(nhdr.clone(), std::fs::read(&nhdr).unwrap());
    let e = volume::load_from(&files, &nhdr).unwrap_err().to_string();
    assert!(e.contains("detached.raw"), "a missing data file is named: {e}");
    files.files.insert(raw.clone(), std::fs::read(&raw).unwrap());
    same(&volume::load_from(&files, &nhdr).unwrap(), &load("nrrd/detached.nhdr"), "detached.nhdr");
    // A NIfTI pair, loaded by either name.
    let orig = standard_nii();
    let mut h = orig[..348].to_vec();
    h[344..348].copy_from_slice(b"ni1\0");
    put_f32(&mut h, 108, 0.0, false);
    let (hdr, img) = (PathBuf::from("case/pair.hdr"), PathBuf::from("case/pair.img"));
    let files = InMemory { files: [(hdr.clone(), h), (img.clone(), orig[352..].to_vec())].into() };
    let want = load("nibabel/standard.nii.gz").voxels;
    assert!(volume::load_from(&files, &hdr).unwrap().voxels == want);
    assert!(volume::load_from(&files, &img).unwrap().voxels == want);
    // Refusals name the path.
    let e = volume::load_from(&files, Path::new("case/other.nii")).unwrap_err().to_string();
    assert!(e.starts_with("case/other.nii: "), "{e}");
    let dcm = PathBuf::from("case/slice.dcm");
    let e = volume::load_from(&InMemory::one(dcm.clone(), vec![0u8; 200]), &dcm).unwrap_err().to_string();
    assert!(e.starts_with("case/slice.dcm: ") && e.contains("folder on disk"), "{e}");
    // A broken file in memory gives the error it gives on disk.
    let dir = tempfile::tempdir().unwrap();
    let short = write(dir.path(), "short.nii", &orig[..420]);
    let on_disk = volume::load(&short).unwrap_err().to_string();
    let in_memory = volume::load_from(&InMemory::one(short.clone(), orig[..420].to_vec()), &short).unwrap_err().to_string();
    assert_eq!(in_memory, on_disk);
}

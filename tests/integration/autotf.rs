//! Auto TF (`volgraph::autotf`, `volgraph tf auto`): the Gaussian-mixture fit
//! on synthetic mixtures with known parameters, the transfer function derived
//! from it, masks (same grid and another grid), the command line end to end
//! (its output pasted into a graph that `volgraph check` accepts), and the
//! MNI template with its grey-matter mask.
//!
//! Exit codes of `volgraph tf auto`: 0 ok; 1 for a bad `--classes` value
//! (checked by `tf::run`, not by clap), a missing or unreadable file, or a
//! mask that selects nothing; 2 only for clap usage errors (e.g. `--classes x`).

use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use volgraph::autotf::{self, AutoTf, AutoTfError, Component, FitOptions, Gmm};
use volgraph::phantom::Phantom;
use volgraph::registry::presets::{TfPoint, eval_tf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A 64-bit LCG (Knuth's MMIX constants) with Box-Muller normals.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        self.0
    }
    /// Uniform in (0, 1).
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// `n` samples of a mixture given as (weight, mean, sigma); each class gets
/// exactly round(weight × n) samples, classes interleaved.
fn mixture(spec: &[(f64, f64, f64)], n: usize, seed: u64) -> Vec<f32> {
    let mut rng = Rng(seed);
    let mut out = Vec::with_capacity(n);
    for &(w, m, s) in spec {
        for _ in 0..(w * n as f64).round() as usize {
            out.push((m + s * rng.normal()) as f32);
        }
    }
    out
}

fn assert_recovers(values: &[f32], spec: &[(f64, f64, f64)]) -> Gmm {
    let gmm = autotf::fit(values, spec.len(), &FitOptions::default()).expect("fit");
    assert_eq!(gmm.components.len(), spec.len());
    for (c, &(w, m, s)) in gmm.components.iter().zip(spec) {
        assert!((c.mean - m).abs() < 2.0, "mean {} vs {m}: {gmm:?}", c.mean);
        assert!((c.sigma - s).abs() < 0.2 * s, "sigma {} vs {s}: {gmm:?}", c.sigma);
        assert!((c.weight - w).abs() < 0.05, "weight {} vs {w}: {gmm:?}", c.weight);
    }
    gmm
}

const THREE: [(f64, f64, f64); 3] = [(0.5, 20.0, 5.0), (0.3, 60.0, 8.0), (0.2, 110.0, 10.0)];

#[test]
fn fit_recovers_a_three_class_mixture() {
    assert_recovers(&mixture(&THREE, 100_000, 1), &THREE);
}

#[test]
fn fit_recovers_two_and_four_class_mixtures() {
    let two = [(0.6, 100.0, 15.0), (0.4, 200.0, 20.0)];
    assert_recovers(&mixture(&two, 50_000, 2), &two);
    let four = [(0.3, 10.0, 4.0), (0.3, 50.0, 6.0), (0.2, 100.0, 8.0), (0.2, 160.0, 10.0)];
    assert_recovers(&mixture(&four, 100_000, 3), &four);
}

#[test]
fn fit_recovers_integer_data() {
    // Rounded to integers (as in uint8 files): one histogram bin per value.
    let spec = [(0.5, 60.0, 6.0), (0.5, 150.0, 9.0)];
    let v: Vec<f32> = mixture(&spec, 50_000, 4).into_iter().map(f32::round).collect();
    assert_recovers(&v, &spec);
}

#[test]
fn fit_is_deterministic_and_ignores_nan() {
    let v = mixture(&THREE, 20_000, 5);
    let a = autotf::fit(&v, 3, &FitOptions::default()).unwrap();
    let mut with_nan = v.clone();
    with_nan.extend([f32::NAN; 500]);
    with_nan.insert(0, f32::NAN);
    assert_eq!(a, autotf::fit(&v, 3, &FitOptions::default()).unwrap());
    assert_eq!(a, autotf::fit(&with_nan, 3, &FitOptions::default()).unwrap());
}

#[test]
fn fit_errors_are_typed() {
    let v = mixture(&THREE, 1000, 6);
    let o = FitOptions::default();
    for k in [0, 1, 5, 7] {
        assert_eq!(autotf::fit(&v, k, &o), Err(AutoTfError::ClassCount(k)));
    }
    assert_eq!(autotf::fit(&[], 3, &o), Err(AutoTfError::Empty));
    assert_eq!(autotf::fit(&[f32::NAN; 10], 3, &o), Err(AutoTfError::Empty));
    assert_eq!(autotf::fit(&[5.0; 100], 2, &o), Err(AutoTfError::TooFewDistinct { found: 1, needed: 2 }));
    assert_eq!(autotf::fit(&[1.0, 2.0, 1.0, 2.0], 3, &o), Err(AutoTfError::TooFewDistinct { found: 2, needed: 3 }));
    assert!(matches!(autotf::fit(&v, 3, &FitOptions { bins: 1, ..o.clone() }), Err(AutoTfError::Options(_))));
    // Exactly as many distinct values as classes is enough.
    let g = autotf::fit(&[1.0, 2.0, 3.0, 3.0], 3, &o).unwrap();
    assert_eq!(g.components.len(), 3);
}

/// Checks what the graph loader checks (`value::tf_points`) and more.
fn assert_valid_tf(tf: &AutoTf) {
    assert!(tf.points.len() >= 2);
    assert!(tf.window_width > 0.0 && tf.window_width.is_finite() && tf.window_center.is_finite(), "{tf:?}");
    for w in tf.points.windows(2) {
        assert!(w[0].x <= w[1].x, "x decreases: {:?}", tf.points);
    }
    for p in &tf.points {
        assert!((0.0..=1.0).contains(&p.x) && p.rgba.iter().all(|c| (0.0..=1.0).contains(c)), "{p:?}");
    }
    assert_eq!(tf.points.first().unwrap().x, 0.0);
    assert_eq!(tf.points.last().unwrap().x, 1.0);
}

/// The TF's colour at data value `v` (windowed as `classify.lut1d` does).
fn tf_at(points: &[TfPoint], center: f64, width: f64, v: f64) -> [f32; 4] {
    eval_tf(points, ((v - center) / width + 0.5) as f32)
}

fn normal_pdf(x: f64, c: &Component) -> f64 {
    let z = (x - c.mean) / c.sigma;
    c.weight * (-0.5 * z * z).exp() / (c.sigma * (2.0 * std::f64::consts::PI).sqrt())
}

/// Class 0 transparent; the others opaque, in distinct colours, opacity rising.
fn assert_separates(points: &[TfPoint], center: f64, width: f64, means: &[f64]) {
    let at: Vec<[f32; 4]> = means.iter().map(|&m| tf_at(points, center, width, m)).collect();
    assert_eq!(at[0][3], 0.0, "lowest class must be transparent: {at:?}");
    for i in 1..at.len() {
        assert!(at[i][3] > at[i - 1][3], "opacity must rise with the class: {at:?}");
        for j in 1..i {
            let diff = (0..3).map(|c| (at[i][c] - at[j][c]).abs()).fold(0.0, f32::max);
            assert!(diff > 0.1, "classes {j} and {i} share a colour: {at:?}");
        }
    }
}

#[test]
fn derived_tf_separates_the_classes() {
    let gmm = autotf::fit(&mixture(&THREE, 100_000, 7), 3, &FitOptions::default()).unwrap();
    let tf = autotf::derive_tf(&gmm);
    assert_valid_tf(&tf);
    let c = &gmm.components;
    assert_eq!(tf.thresholds.len(), 2);
    for (i, t) in tf.thresholds.iter().enumerate() {
        assert!(c[i].mean < *t && *t < c[i + 1].mean, "threshold {t} not between {} and {}", c[i].mean, c[i + 1].mean);
        // Well separated classes: the weighted densities really cross there.
        let (a, b) = (normal_pdf(*t, &c[i]), normal_pdf(*t, &c[i + 1]));
        assert!((a - b).abs() < 1e-6 * a.max(b), "densities {a} vs {b} at {t}");
    }
    let lo = c[0].mean - 2.0 * c[0].sigma;
    let hi = c[2].mean + 2.0 * c[2].sigma;
    assert!((tf.window_center - (lo + hi) / 2.0).abs() < 1e-9 && (tf.window_width - (hi - lo)).abs() < 1e-9, "{tf:?}");
    let means: Vec<f64> = c.iter().map(|c| c.mean).collect();
    assert_separates(&tf.points, tf.window_center, tf.window_width, &means);
    // Just past each threshold the next class's colour is (nearly) reached: short ramps.
    for (i, t) in tf.thresholds.iter().enumerate() {
        let past = tf_at(&tf.points, tf.window_center, tf.window_width, t + 0.05 * tf.window_width);
        let plateau = tf_at(&tf.points, tf.window_center, tf.window_width, means[i + 1]);
        assert_eq!(past, plateau, "ramp at threshold {i} is longer than 5% of the window");
    }
}

#[test]
fn derived_tf_for_two_and_four_classes_and_close_classes() {
    let cases = [
        vec![(0.5, 0.0, 1.0), (0.5, 10.0, 1.0)],
        vec![(0.25, 0.0, 1.0), (0.25, 10.0, 2.0), (0.25, 20.0, 1.0), (0.25, 40.0, 5.0)],
        // Overlapping classes of very different weight: the midpoint fallback.
        vec![(0.999, 0.0, 100.0), (0.001, 1.0, 0.1)],
        // Identical means.
        vec![(0.5, 3.0, 1.0), (0.5, 3.0, 1.0), (0.5, 3.0, 1.0)],
    ];
    for spec in cases {
        let gmm = Gmm { components: spec.iter().map(|&(weight, mean, sigma)| Component { weight, mean, sigma }).collect() };
        let tf = autotf::derive_tf(&gmm);
        assert_valid_tf(&tf);
        assert_eq!(tf.thresholds.len(), spec.len() - 1);
        for (i, t) in tf.thresholds.iter().enumerate() {
            assert!(spec[i].1 <= *t && *t <= spec[i + 1].1, "{t} outside {spec:?}");
        }
        if spec[0].1 < spec[1].1 && spec[0].2 < 10.0 {
            let means: Vec<f64> = spec.iter().map(|s| s.1).collect();
            assert_separates(&tf.points, tf.window_center, tf.window_width, &means);
        }
    }
}

/// Parses a `to_toml` snippet the way a graph file's params are parsed.
fn parse_snippet(text: &str) -> (Vec<TfPoint>, f64, f64) {
    let table: toml::Table = toml::from_str(text).unwrap_or_else(|e| panic!("snippet is not TOML: {e}\n{text}"));
    let get = |k: &str| volgraph::value::Value::from_toml(&table[k]).unwrap();
    let points = volgraph::value::tf_points(&get("tf")).unwrap_or_else(|e| panic!("bad tf: {e}\n{text}"));
    (points, get("window_center").as_f64().unwrap(), get("window_width").as_f64().unwrap())
}

#[test]
fn to_toml_round_trips_and_documents_the_classes() {
    let gmm = autotf::fit(&mixture(&THREE, 50_000, 8), 3, &FitOptions::default()).unwrap();
    let tf = autotf::derive_tf(&gmm);
    let text = autotf::to_toml(&tf);
    let (points, c, w) = parse_snippet(&text);
    assert_eq!(points.len(), tf.points.len());
    for (a, b) in points.iter().zip(&tf.points) {
        assert!((a.x - b.x).abs() < 1e-5 && (0..4).all(|i| (a.rgba[i] - b.rgba[i]).abs() < 1e-4), "{a:?} vs {b:?}");
    }
    assert!((c - tf.window_center).abs() < 1e-4 * tf.window_width && (w - tf.window_width).abs() < 1e-4 * tf.window_width);
    let comments: Vec<&str> = text.lines().filter(|l| l.starts_with('#')).collect();
    for i in 0..3 {
        assert!(comments.iter().any(|l| l.contains(&format!("class {i}:")) && l.contains("weight") && l.contains("sigma")), "{text}");
    }
    assert!(comments.iter().any(|l| l.contains("thresholds")), "{text}");
}

// ---- masks -------------------------------------------------------------

/// 32³ voxels of 1 mm centred on the origin: inside the box x ∈ [0, 10),
/// y ∈ [−6, 6), z ∈ [−8, 8) (1920 voxels) ~N(100, 5) below z = 0 and
/// ~N(200, 8) above; outside ~N(1000, 5).
fn box_phantom() -> Phantom {
    let mut p = Phantom::centred([32; 3], [1.0; 3]);
    let noise: Vec<f64> = {
        let mut r = Rng(11);
        (0..p.values.len()).map(|_| r.normal()).collect()
    };
    let dims = p.dims;
    p.fill(|w, [i, j, k]| {
        let n = noise[i + dims[0] * (j + dims[1] * k)];
        (if in_box(w) { if w.z < 0.0 { 100.0 + 5.0 * n } else { 200.0 + 8.0 * n } } else { 1000.0 + 5.0 * n }) as f32
    });
    p
}

fn in_box(w: glam::DVec3) -> bool {
    (0.0..10.0).contains(&w.x) && (-6.0..6.0).contains(&w.y) && (-8.0..8.0).contains(&w.z)
}

fn write(dir: &Path, name: &str, p: &Phantom) -> PathBuf {
    let path = dir.join(name);
    p.write_nifti(&path).unwrap();
    path
}

fn load(p: &Path) -> volgraph::volume::Volume {
    volgraph::volume::load(p).unwrap()
}

#[test]
fn the_mask_restricts_the_fit() {
    let dir = tempfile::tempdir().unwrap();
    let vol = load(&write(dir.path(), "vol.nii", &box_phantom()));
    let mut m = Phantom::centred([32; 3], [1.0; 3]);
    m.fill(|w, _| if in_box(w) { 1.0 } else { 0.0 });
    let mask = load(&write(dir.path(), "mask.nii", &m));

    // Without the mask the outside class dominates the fit.
    let all = autotf::mask_values(&vol, None).unwrap();
    assert_eq!(all.len(), 32 * 32 * 32);
    let g = autotf::fit(&all, 3, &FitOptions::default()).unwrap();
    assert!((g.components[2].mean - 1000.0).abs() < 2.0, "{g:?}");

    let inside = autotf::mask_values(&vol, Some(&mask)).unwrap();
    assert_eq!(inside.len(), 10 * 12 * 16);
    assert!(inside.iter().all(|v| *v < 500.0));
    let g = autotf::fit(&inside, 2, &FitOptions::default()).unwrap();
    assert!((g.components[0].mean - 100.0).abs() < 2.0 && (g.components[1].mean - 200.0).abs() < 2.0, "{g:?}");
    assert!((g.components[0].weight - 0.5).abs() < 0.05, "{g:?}");
    let g = autotf::fit(&inside, 3, &FitOptions::default()).unwrap();
    assert!(g.components.iter().all(|c| c.mean < 500.0), "third class leaked in: {g:?}");
}

#[test]
fn the_mask_may_lie_on_another_grid() {
    let dir = tempfile::tempdir().unwrap();
    let vol = load(&write(dir.path(), "vol.nii", &box_phantom()));
    let mut fine = Phantom::centred([32; 3], [1.0; 3]);
    fine.fill(|w, _| if in_box(w) { 1.0 } else { 0.0 });
    let fine = load(&write(dir.path(), "fine.nii", &fine));
    // 2 mm voxels, x flipped, same world box [−16, 16]³; the box's faces lie on
    // cell faces. Cells left of x = 0 hold 50, below half the maximum (200).
    let mut coarse = Phantom::new([16; 3], [-2.0, 2.0, 2.0], [15.0, -15.0, -15.0]);
    coarse.fill(|w, _| {
        if in_box(w) {
            200.0
        } else if w.x < 0.0 {
            50.0
        } else {
            0.0
        }
    });
    let coarse = load(&write(dir.path(), "coarse.nii", &coarse));
    assert!(coarse.affine.col(0).x < 0.0, "the coarse mask's x axis should be flipped");

    let a = autotf::mask_values(&vol, Some(&fine)).unwrap();
    let b = autotf::mask_values(&vol, Some(&coarse)).unwrap();
    assert_eq!(a.len(), 1920);
    assert_eq!(a, b);
}

#[test]
fn an_empty_mask_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let vol = load(&write(dir.path(), "vol.nii", &box_phantom()));
    let zero_path = write(dir.path(), "zero.nii", &Phantom::centred([8; 3], [1.0; 3]));
    let zero = load(&zero_path);
    // A full mask, but 1 m away from the volume.
    let mut far = Phantom::new([8; 3], [1.0; 3], [1000.0, 0.0, 0.0]);
    far.fill(|_, _| 1.0);
    let far_path = write(dir.path(), "far.nii", &far);
    let far = load(&far_path);
    for (mask, path) in [(zero, zero_path), (far, far_path)] {
        let e = autotf::mask_values(&vol, Some(&mask)).unwrap_err();
        assert!(matches!(e, AutoTfError::EmptyMask { .. }), "{e:?}");
        assert!(e.to_string().contains(&*path.to_string_lossy()), "{e}");
    }
}

// ---- command line ------------------------------------------------------

fn volgraph(args: &[&std::ffi::OsStr]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_volgraph")).args(args).current_dir(root()).output().expect("run volgraph");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn os(s: &str) -> &std::ffi::OsStr {
    s.as_ref()
}

/// 32³ voxels in three slabs along x: ~N(20, 5), ~N(60, 8), ~N(110, 10).
fn slab_phantom() -> Phantom {
    let mut p = Phantom::centred([32; 3], [1.0; 3]);
    let mut r = Rng(21);
    let noise: Vec<f64> = (0..p.values.len()).map(|_| r.normal()).collect();
    let dims = p.dims;
    p.fill(|w, [i, j, k]| {
        let n = noise[i + dims[0] * (j + dims[1] * k)];
        (if w.x < -5.0 {
            20.0 + 5.0 * n
        } else if w.x < 5.0 {
            60.0 + 8.0 * n
        } else {
            110.0 + 10.0 * n
        }) as f32
    });
    p
}

#[test]
fn cli_output_pastes_into_a_graph_that_checks() {
    let dir = tempfile::tempdir().unwrap();
    let vol = write(dir.path(), "vol.nii", &slab_phantom());
    let (code, snippet, err) = volgraph(&[os("tf"), os("auto"), vol.as_os_str(), os("--classes"), os("3")]);
    assert_eq!(code, 0, "{err}");
    assert!(snippet.contains("window_center") && snippet.contains("tf = ["), "{snippet}");
    let graph = format!(
        "[scene]\nsize = [64, 64]\n\n\
         [[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"vol.nii\" }}\n\n\
         [[node]]\nid = 2\nkind = \"classify.lut1d\"\ninputs = {{ in = 1 }}\n[node.params]\n{snippet}\n\
         [[node]]\nid = 3\nkind = \"combine.linear\"\ninputs = {{ in = [2] }}\n\n\
         [[node]]\nid = 4\nkind = \"composite.front_to_back\"\ninputs = {{ in = 3 }}\n"
    );
    let gpath = dir.path().join("auto.toml");
    std::fs::write(&gpath, &graph).unwrap();
    let (code, _, err) = volgraph(&[os("check"), gpath.as_os_str()]);
    assert_eq!(code, 0, "{err}\n{graph}");

    // What the graph now says classifies the three slabs apart.
    let g = volgraph::graph::file::load(&gpath).unwrap();
    let params = &g.node(2).unwrap().params;
    let points = volgraph::value::tf_points(&params["tf"]).unwrap();
    let (c, w) = (params["window_center"].as_f64().unwrap(), params["window_width"].as_f64().unwrap());
    assert_separates(&points, c, w, &[20.0, 60.0, 110.0]);
    assert!(c - w / 2.0 < 20.0 && c + w / 2.0 > 110.0, "window {c} / {w}");
}

#[test]
fn cli_mask_option_restricts_the_fit() {
    let dir = tempfile::tempdir().unwrap();
    let vol = write(dir.path(), "vol.nii", &box_phantom());
    let mut m = Phantom::new([16; 3], [-2.0, 2.0, 2.0], [15.0, -15.0, -15.0]);
    m.fill(|w, _| if in_box(w) { 1.0 } else { 0.0 });
    let mask = write(dir.path(), "mask.nii", &m);
    let (code, out, err) = volgraph(&[os("tf"), os("auto"), vol.as_os_str(), os("--mask"), mask.as_os_str(), os("--classes"), os("2")]);
    assert_eq!(code, 0, "{err}");
    let (points, c, w) = parse_snippet(&out);
    assert_separates(&points, c, w, &[100.0, 200.0]);
    assert!(c + w / 2.0 < 500.0, "the outside class is in the window: {out}");
}

#[test]
fn cli_bad_inputs_exit_1_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let vol = write(dir.path(), "vol.nii", &slab_phantom());
    for k in ["7", "1"] {
        let (code, out, err) = volgraph(&[os("tf"), os("auto"), vol.as_os_str(), os("--classes"), os(k)]);
        assert_eq!(code, 1, "{err}");
        assert!(out.is_empty() && err.contains(&format!("--classes {k}")) && err.contains("2, 3 or 4"), "{err}");
    }
    let missing = dir.path().join("no_such_volume.nii");
    let (code, _, err) = volgraph(&[os("tf"), os("auto"), missing.as_os_str()]);
    assert_eq!(code, 1);
    assert!(err.contains(&*missing.to_string_lossy()), "{err}");
    let (code, _, err) = volgraph(&[os("tf"), os("auto"), vol.as_os_str(), os("--mask"), missing.as_os_str()]);
    assert_eq!(code, 1);
    assert!(err.contains(&*missing.to_string_lossy()), "{err}");
    let zero = write(dir.path(), "zero.nii", &Phantom::centred([8; 3], [1.0; 3]));
    let (code, _, err) = volgraph(&[os("tf"), os("auto"), vol.as_os_str(), os("--mask"), zero.as_os_str()]);
    assert_eq!(code, 1);
    assert!(err.contains(&*zero.to_string_lossy()) && err.contains("selects no voxel"), "{err}");
    // A value clap cannot parse is a usage error.
    assert_eq!(volgraph(&[os("tf"), os("auto"), vol.as_os_str(), os("--classes"), os("three")]).0, 2);
}

// ---- real data ---------------------------------------------------------

#[test]
fn mni_t1_inside_the_grey_matter_mask() {
    let t1 = load(&root().join("data/mni_icbm152_t1.nii.gz"));
    let gm = load(&root().join("data/mni_icbm152_gm.nii.gz"));
    let values = autotf::mask_values(&t1, Some(&gm)).unwrap();
    // Same grid: exactly the voxels with p(GM) > 0.5 × 255.
    let gmv = gm.frame_f32(0);
    let max = gmv.iter().copied().fold(0.0, f32::max);
    assert_eq!(values.len(), gmv.iter().filter(|v| **v > 0.5 * max).count());
    let g = autotf::fit(&values, 3, &FitOptions::default()).unwrap();
    let c = &g.components;
    assert!(c[0].mean < c[1].mean && c[1].mean < c[2].mean, "{g:?}");
    assert!(c.iter().all(|c| c.weight > 0.05 && c.mean > 0.0 && c.mean < 255.0), "{g:?}");
    // The dominant class is cortex (T1 ≈ 170 in this template; WM ≈ 215).
    let top = c.iter().max_by(|a, b| a.weight.total_cmp(&b.weight)).unwrap();
    assert!((150.0..190.0).contains(&top.mean), "{g:?}");
    assert_valid_tf(&autotf::derive_tf(&g));

    let (code, out, err) =
        volgraph(&[os("tf"), os("auto"), os("data/mni_icbm152_t1.nii.gz"), os("--mask"), os("data/mni_icbm152_gm.nii.gz")]);
    assert_eq!(code, 0, "{err}");
    parse_snippet(&out);
}

// ---- never panics ------------------------------------------------------

fn value() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -1000.0f32..1000.0,
        2 => any::<f32>(),
        1 => prop::sample::select(vec![0.0f32, 1.0, 2.0, -0.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MAX, -f32::MAX, 1e-40]),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn fit_never_panics(values in prop::collection::vec(value(), 0..400), classes in 0usize..6) {
        match autotf::fit(&values, classes, &FitOptions::default()) {
            Ok(g) => {
                prop_assert!((2..=4).contains(&classes));
                prop_assert_eq!(g.components.len(), classes);
                let sum: f64 = g.components.iter().map(|c| c.weight).sum();
                prop_assert!((sum - 1.0).abs() < 1e-6, "weights sum to {}", sum);
                for c in &g.components {
                    prop_assert!(c.sigma > 0.0 && c.sigma.is_finite(), "{:?}", c);
                    prop_assert!(c.mean.is_finite() && c.weight >= 0.0, "{:?}", c);
                }
                for w in g.components.windows(2) {
                    prop_assert!(w[0].mean <= w[1].mean);
                }
                let tf = autotf::derive_tf(&g);
                for w in tf.points.windows(2) {
                    prop_assert!(w[0].x <= w[1].x);
                }
                for p in &tf.points {
                    prop_assert!((0.0..=1.0).contains(&p.x) && p.rgba.iter().all(|c| (0.0..=1.0).contains(c)));
                }
                prop_assert!(tf.window_width > 0.0 && tf.window_center.is_finite());
            }
            Err(AutoTfError::ClassCount(k)) => prop_assert!(k == classes && !(2..=4).contains(&classes)),
            Err(AutoTfError::Empty) => prop_assert!(values.iter().all(|v| !v.is_finite())),
            Err(AutoTfError::TooFewDistinct { found, needed }) => prop_assert!(found < needed && needed == classes),
            Err(e) => prop_assert!(false, "unexpected error {}", e),
        }
    }
}

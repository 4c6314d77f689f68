//! Automatic transfer functions ("Auto TF"): a Gaussian mixture fitted to a
//! volume's histogram, optionally inside a mask, turned into a
//! `classify.lut1d` transfer function that separates the classes.
//!
//! This is the AVM paper's §4.2 ("the transfer function for the brain is
//! automatically derived from the histogram of the brain using a fit of a
//! multi-Gaussian mixture model"): [`mask_values`] gathers the values inside
//! a brain (or any) mask, [`fit`] runs EM for 2–4 classes, [`derive_tf`]
//! places the window and the class thresholds, and [`to_toml`] prints the
//! params for a `classify.lut1d` node. `volgraph tf auto` (`cli::tf`) is the
//! command-line front end.
//!
//! # The fit
//! EM runs on a histogram, not on the samples: [`FitOptions::bins`] bins over
//! the [min, max] of the finite values (integer data whose range fits gets one
//! bin per integer), each bin a point mass at its centre. It is deterministic
//! (initial means at the quantiles (i + ½)/k of the histogram, equal weights),
//! keeps every variance above (bin width)², and stops when the mean
//! log-likelihood per sample changes by less than [`FitOptions::tolerance`] or
//! after [`FitOptions::max_iterations`]. NaN and ±∞ are ignored.
//!
//! # The transfer function
//! The window spans [mean₀ − 2σ₀, mean_last + 2σ_last]. The threshold between
//! neighbouring classes is where their weighted densities are equal (the root
//! of the quadratic between the two means; the midpoint when there is none).
//! The lowest class is transparent; each higher class gets a colour of
//! [`PALETTE`] and a higher opacity, as a plateau between its thresholds, with
//! linear ramps of [`RAMP`] of the window (narrower where classes are close)
//! centred on the thresholds.

use crate::registry::presets::TfPoint;
use crate::volume::Volume;
use glam::DVec4;
use std::path::PathBuf;

/// One Gaussian of the mixture, in data units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Component {
    /// Mixing weight; the weights of a [`Gmm`] sum to 1.
    pub weight: f64,
    pub mean: f64,
    /// Standard deviation (> 0).
    pub sigma: f64,
}

/// A 1-D Gaussian mixture, components sorted by mean.
#[derive(Debug, Clone, PartialEq)]
pub struct Gmm {
    pub components: Vec<Component>,
}

impl Gmm {
    /// The mixture density at `x`.
    pub fn density(&self, x: f64) -> f64 {
        self.components.iter().map(|c| c.weight * normal_pdf(x, c.mean, c.sigma)).sum()
    }
}

/// Settings of [`fit`].
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// Histogram bins over [min, max] (at least 2).
    pub bins: usize,
    /// Upper bound on EM iterations (at least 1).
    pub max_iterations: usize,
    /// Convergence: change of the mean log-likelihood per sample.
    pub tolerance: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions { bins: 512, max_iterations: 1000, tolerance: 1e-10 }
    }
}

/// Why no mixture or no values could be had.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AutoTfError {
    #[error("the number of classes must be 2, 3 or 4 (got {0})")]
    ClassCount(usize),
    #[error("no values to fit (the input is empty or all NaN)")]
    Empty,
    #[error("only {found} distinct value(s) at histogram resolution; a {needed}-class fit needs at least {needed}")]
    TooFewDistinct { found: usize, needed: usize },
    #[error("invalid fit options: {0}")]
    Options(String),
    #[error("{}: the mask selects no voxel of {}", mask.display(), volume.display())]
    EmptyMask { mask: PathBuf, volume: PathBuf },
}

/// Colours of classes 1, 2, 3 (class 0 is transparent): salmon, cream, sky blue.
pub const PALETTE: [[f32; 3]; 3] = [[0.85, 0.42, 0.32], [0.96, 0.91, 0.74], [0.35, 0.62, 0.95]];

/// Opacity of the highest class; class i of k has `MAX_ALPHA × i / (k − 1)`.
pub const MAX_ALPHA: f32 = 0.6;

/// Half-width of the ramps at the thresholds, as a fraction of the window.
pub const RAMP: f64 = 0.02;

fn normal_pdf(x: f64, mean: f64, sigma: f64) -> f64 {
    let z = (x - mean) / sigma;
    (-0.5 * z * z).exp() / (sigma * (2.0 * std::f64::consts::PI).sqrt())
}

/// A histogram: bin centres, counts, bin width.
struct Histogram {
    centres: Vec<f64>,
    counts: Vec<f64>,
    width: f64,
    total: f64,
}

fn histogram(values: &[f32], bins: usize) -> Option<Histogram> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    let mut integer = true;
    for &v in values.iter().filter(|v| v.is_finite()) {
        let v = v as f64;
        lo = lo.min(v);
        hi = hi.max(v);
        integer &= v.fract() == 0.0;
    }
    if lo > hi {
        return None;
    }
    // Integer data whose range fits: one bin per integer (no comb artefacts).
    let (start, width, n) = if integer && hi - lo < bins as f64 {
        (lo - 0.5, 1.0, (hi - lo) as usize + 1)
    } else if hi == lo {
        (lo - 0.5, 1.0, 1)
    } else {
        (lo, (hi - lo) / bins as f64, bins)
    };
    let mut counts = vec![0.0; n];
    for &v in values.iter().filter(|v| v.is_finite()) {
        let b = (((v as f64) - start) / width).floor();
        let b = if b.is_finite() { (b.max(0.0) as usize).min(n - 1) } else { 0 };
        counts[b] += 1.0;
    }
    let centres = (0..n).map(|b| start + (b as f64 + 0.5) * width).collect();
    let total = counts.iter().sum();
    Some(Histogram { centres, counts, width, total })
}

/// `ln Σ exp(x)` without overflow.
fn log_sum_exp(xs: &[f64]) -> f64 {
    let m = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + xs.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
}

/// Fits a `classes`-component Gaussian mixture (2 ≤ classes ≤ 4) to the
/// finite values by histogram EM (see the module docs).
pub fn fit(values: &[f32], classes: usize, opts: &FitOptions) -> Result<Gmm, AutoTfError> {
    if !(2..=4).contains(&classes) {
        return Err(AutoTfError::ClassCount(classes));
    }
    if opts.bins < 2 || opts.max_iterations == 0 || opts.tolerance.is_nan() || opts.tolerance < 0.0 {
        return Err(AutoTfError::Options(format!(
            "bins must be ≥ 2, max_iterations ≥ 1 and tolerance ≥ 0 (got {}, {}, {})",
            opts.bins, opts.max_iterations, opts.tolerance
        )));
    }
    let h = histogram(values, opts.bins).ok_or(AutoTfError::Empty)?;
    // Only occupied bins matter from here on.
    let occupied: Vec<(f64, f64)> = h.centres.iter().zip(&h.counts).filter(|(_, n)| **n > 0.0).map(|(c, n)| (*c, *n)).collect();
    if occupied.len() < classes {
        return Err(AutoTfError::TooFewDistinct { found: occupied.len(), needed: classes });
    }
    let k = classes;
    let total = h.total;
    let var_floor = h.width * h.width;

    // Initial means: the (i + ½)/k quantiles, moved to distinct occupied bins.
    let mut ranks = Vec::with_capacity(k);
    let mut cum = 0.0;
    let mut r = 0;
    for i in 0..k {
        let q = (i as f64 + 0.5) / k as f64 * total;
        while r + 1 < occupied.len() && cum + occupied[r].1 < q {
            cum += occupied[r].1;
            r += 1;
        }
        ranks.push(r);
    }
    let m = occupied.len();
    for i in 0..k {
        ranks[i] = ranks[i].clamp(i, m - k + i);
        if i > 0 && ranks[i] <= ranks[i - 1] {
            ranks[i] = ranks[i - 1] + 1;
        }
    }
    let mean_all = occupied.iter().map(|(c, n)| c * n).sum::<f64>() / total;
    let var_all = occupied.iter().map(|(c, n)| n * (c - mean_all).powi(2)).sum::<f64>() / total;
    let sigma0 = (var_all.sqrt() / k as f64).max(var_floor.sqrt());
    let mut comps: Vec<Component> =
        ranks.iter().map(|&r| Component { weight: 1.0 / k as f64, mean: occupied[r].0, sigma: sigma0 }).collect();

    let mut resp = vec![0.0; occupied.len() * k];
    let mut logp = vec![0.0; k];
    let mut prev_ll = f64::NEG_INFINITY;
    for _ in 0..opts.max_iterations {
        // E step: responsibilities and the log-likelihood.
        let mut ll = 0.0;
        let log_norm: Vec<f64> = comps.iter().map(|c| c.weight.ln() - c.sigma.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()).collect();
        for (b, &(x, n)) in occupied.iter().enumerate() {
            for (j, c) in comps.iter().enumerate() {
                let z = (x - c.mean) / c.sigma;
                logp[j] = log_norm[j] - 0.5 * z * z;
            }
            let lse = log_sum_exp(&logp);
            ll += n * lse;
            for j in 0..k {
                resp[b * k + j] = if lse.is_finite() { (logp[j] - lse).exp() } else { 1.0 / k as f64 };
            }
        }
        // M step.
        for (j, c) in comps.iter_mut().enumerate() {
            let nk: f64 = occupied.iter().enumerate().map(|(b, (_, n))| n * resp[b * k + j]).sum();
            if nk.is_nan() || nk <= total * 1e-12 {
                // A component that lost all its mass keeps its place, with a token weight.
                c.weight = 1e-12;
                continue;
            }
            let mean = occupied.iter().enumerate().map(|(b, (x, n))| n * resp[b * k + j] * x).sum::<f64>() / nk;
            let var = occupied.iter().enumerate().map(|(b, (x, n))| n * resp[b * k + j] * (x - mean).powi(2)).sum::<f64>() / nk;
            c.weight = nk / total;
            c.mean = mean;
            c.sigma = var.max(var_floor).sqrt();
        }
        let wsum: f64 = comps.iter().map(|c| c.weight).sum();
        for c in &mut comps {
            c.weight /= wsum;
        }
        let done = ((ll - prev_ll) / total).abs() < opts.tolerance;
        prev_ll = ll;
        if done {
            break;
        }
    }
    comps.sort_by(|a, b| a.mean.total_cmp(&b.mean));
    Ok(Gmm { components: comps })
}

/// Frame 0 of `volume`, restricted to the voxels whose world position falls
/// in `mask` (mask value > ½ × the mask's maximum, nearest mask voxel, through
/// both affines, so the mask may lie on another grid). Without a mask: all
/// of frame 0. NaN values are kept (the fit ignores them).
pub fn mask_values(volume: &Volume, mask: Option<&Volume>) -> Result<Vec<f32>, AutoTfError> {
    let values = volume.frame_f32(0);
    let Some(mask) = mask else {
        return Ok(values);
    };
    let empty = || AutoTfError::EmptyMask { mask: mask.source.clone(), volume: volume.source.clone() };
    let mv = mask.frame_f32(0);
    let max = mv.iter().copied().filter(|v| !v.is_nan()).fold(f32::NEG_INFINITY, f32::max);
    if max.is_nan() || max <= 0.0 {
        return Err(empty());
    }
    let cut = 0.5 * max;
    let [nx, ny, nz] = volume.dims;
    let [mx, my, mz] = mask.dims;
    let to_mask = mask.world_to_voxel() * volume.affine;
    let step = to_mask.col(0);
    let mut out = Vec::new();
    for k in 0..nz {
        for j in 0..ny {
            let mut p = to_mask * DVec4::new(0.0, j as f64, k as f64, 1.0);
            for i in 0..nx {
                let (a, b, c) = ((p.x + 0.5).floor(), (p.y + 0.5).floor(), (p.z + 0.5).floor());
                if a >= 0.0 && b >= 0.0 && c >= 0.0 && a < mx as f64 && b < my as f64 && c < mz as f64 {
                    let mi = a as usize + mx * (b as usize + my * c as usize);
                    if mv[mi] > cut {
                        out.push(values[i + nx * (j + ny * k)]);
                    }
                }
                p += step;
            }
        }
    }
    if out.is_empty() { Err(empty()) } else { Ok(out) }
}

/// A transfer function derived from a mixture, with what it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct AutoTf {
    /// Data value at x = 0.5.
    pub window_center: f64,
    /// Data units across x ∈ [0, 1] (> 0).
    pub window_width: f64,
    /// Control points, x ∈ [0, 1] non-decreasing, straight RGBA in [0, 1].
    pub points: Vec<TfPoint>,
    pub gmm: Gmm,
    /// Data values between class i and i + 1 (`components.len() − 1` of them).
    pub thresholds: Vec<f64>,
}

/// Where `w1·N(μ1, σ1)` and `w2·N(μ2, σ2)` are equal between μ1 < μ2; the
/// midpoint when no root lies strictly between them.
pub fn threshold(a: &Component, b: &Component) -> f64 {
    let d = b.mean - a.mean;
    let mid = 0.5 * (a.mean + b.mean);
    if d.is_nan() || d <= 0.0 || !d.is_finite() {
        return mid;
    }
    // In t = (x − μ1)/d the means are 0 and 1: −t²/2s1² + (t−1)²/2s2² + L = 0.
    let (s1, s2) = (a.sigma / d, b.sigma / d);
    let l = (a.weight * b.sigma / (b.weight * a.sigma)).ln();
    let qa = 0.5 / (s2 * s2) - 0.5 / (s1 * s1);
    let qb = -1.0 / (s2 * s2);
    let qc = 0.5 / (s2 * s2) + l;
    let mut roots = Vec::new();
    if qa.abs() < 1e-12 * qb.abs() {
        roots.push(-qc / qb);
    } else {
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            // Stable form: no cancellation between −b and √disc.
            let q = -0.5 * (qb + qb.signum() * disc.sqrt());
            roots.push(q / qa);
            if q != 0.0 {
                roots.push(qc / q);
            }
        }
    }
    roots
        .into_iter()
        .filter(|t| t.is_finite() && *t > 0.0 && *t < 1.0)
        .min_by(|x, y| (x - 0.5).abs().total_cmp(&(y - 0.5).abs()))
        .map(|t| a.mean + t * d)
        .filter(|x| x.is_finite())
        .unwrap_or(mid)
}

/// The transfer function separating the mixture's classes (see the module docs).
pub fn derive_tf(gmm: &Gmm) -> AutoTf {
    let cs = &gmm.components;
    let (Some(first), Some(last)) = (cs.first(), cs.last()) else {
        return AutoTf {
            window_center: 0.5,
            window_width: 1.0,
            points: vec![TfPoint { x: 0.0, rgba: [0.0; 4] }, TfPoint { x: 1.0, rgba: [0.0; 4] }],
            gmm: gmm.clone(),
            thresholds: Vec::new(),
        };
    };
    let lo = first.mean - 2.0 * first.sigma;
    let hi = last.mean + 2.0 * last.sigma;
    let floor = 1e-9 * (1.0 + lo.abs().max(hi.abs()));
    let width = (hi - lo).max(floor);
    let center = 0.5 * (lo + hi);
    let thresholds: Vec<f64> = cs.windows(2).map(|w| threshold(&w[0], &w[1])).collect();
    let to_x = |v: f64| ((v - lo) / width).clamp(0.0, 1.0);
    let k = cs.len();
    let colour = |i: usize| -> [f32; 4] {
        if i == 0 {
            let [r, g, b] = PALETTE[0];
            [r, g, b, 0.0]
        } else {
            let [r, g, b] = PALETTE[(i - 1) % PALETTE.len()];
            [r, g, b, MAX_ALPHA * i as f32 / (k - 1) as f32]
        }
    };
    let mut points = vec![TfPoint { x: 0.0, rgba: colour(0) }];
    for (i, &t) in thresholds.iter().enumerate() {
        let xt = to_x(t);
        // Keep both class means on their plateaus.
        let room = (xt - to_x(cs[i].mean)).min(to_x(cs[i + 1].mean) - xt).max(0.0);
        let r = RAMP.min(0.5 * room);
        let prev = points.last().map_or(0.0, |p| p.x as f64);
        let x0 = (xt - r).max(prev);
        let x1 = (xt + r).max(x0);
        points.push(TfPoint { x: x0 as f32, rgba: colour(i) });
        points.push(TfPoint { x: x1 as f32, rgba: colour(i + 1) });
    }
    let prev = points.last().map_or(0.0, |p| p.x);
    points.push(TfPoint { x: prev.max(1.0), rgba: colour(k - 1) });
    for w in 1..points.len() {
        if points[w].x < points[w - 1].x {
            points[w].x = points[w - 1].x;
        }
    }
    AutoTf { window_center: center, window_width: width, points, gmm: gmm.clone(), thresholds }
}

/// A number with about five significant digits, as a TOML float.
fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x:?}");
    }
    let mag = x.abs().log10().floor() as i32;
    if (-4..=9).contains(&mag) { format!("{:.*}", (4 - mag).max(1) as usize, x) } else { format!("{x:.4e}") }
}

/// The params of a `classify.lut1d` node, to paste under its
/// `[node.params]`, after `#` comments listing the classes and thresholds.
pub fn to_toml(tf: &AutoTf) -> String {
    let mut s = format!("# Auto TF (AVM paper §4.2): {}-class Gaussian mixture of the histogram\n", tf.gmm.components.len());
    for (i, c) in tf.gmm.components.iter().enumerate() {
        let note = if i == 0 { " (transparent)" } else { "" };
        s.push_str(&format!("# class {i}: weight {:.4}, mean {}, sigma {}{note}\n", c.weight, num(c.mean), num(c.sigma)));
    }
    let th: Vec<String> = tf.thresholds.iter().map(|t| num(*t)).collect();
    s.push_str(&format!("# thresholds: {}\n", th.join(", ")));
    s.push_str("tf = [\n");
    for p in &tf.points {
        let [r, g, b, a] = p.rgba.map(|v| v.clamp(0.0, 1.0));
        s.push_str(&format!("  [{:.6}, {r:.4}, {g:.4}, {b:.4}, {a:.4}],\n", p.x.clamp(0.0, 1.0)));
    }
    s.push_str("]\n");
    s.push_str(&format!("window_center = {:?}\n", tf.window_center as f32));
    s.push_str(&format!("window_width = {:?}\n", tf.window_width as f32));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn comp(weight: f64, mean: f64, sigma: f64) -> Component {
        Component { weight, mean, sigma }
    }

    #[test]
    fn threshold_of_equal_gaussians_is_the_midpoint() {
        let t = threshold(&comp(0.5, 10.0, 2.0), &comp(0.5, 20.0, 2.0));
        assert!((t - 15.0).abs() < 1e-9, "{t}");
    }

    #[test]
    fn threshold_has_equal_weighted_densities() {
        let (a, b) = (comp(0.7, 10.0, 2.0), comp(0.3, 20.0, 5.0));
        let t = threshold(&a, &b);
        assert!(t > 10.0 && t < 20.0, "{t}");
        let da = a.weight * normal_pdf(t, a.mean, a.sigma);
        let db = b.weight * normal_pdf(t, b.mean, b.sigma);
        assert!((da - db).abs() < 1e-9 * da.max(db), "{da} vs {db}");
    }

    #[test]
    fn threshold_falls_back_to_the_midpoint() {
        // A tiny narrow class inside a huge wide one: their densities cross
        // only outside [μ1, μ2] (if at all).
        let t = threshold(&comp(0.999, 0.0, 100.0), &comp(1e-5, 1.0, 0.1));
        assert_eq!(t, 0.5);
    }

    #[test]
    fn histogram_of_integers_has_one_bin_per_value() {
        let h = histogram(&[0.0, 1.0, 1.0, 3.0, f32::NAN], 512).unwrap();
        assert_eq!(h.counts, vec![1.0, 2.0, 0.0, 1.0]);
        assert_eq!(h.centres, vec![0.0, 1.0, 2.0, 3.0]);
    }

    #[test]
    fn numbers_print_as_toml_floats() {
        for (x, s) in [(0.0, "0.0"), (123.456, "123.46"), (1.5e-7, "1.5000e-7"), (-2.0, "-2.0000")] {
            assert_eq!(num(x), s);
        }
    }
}

//! Multiplanar reconstruction on the CPU: axial, coronal and sagittal slices
//! through the crosshair, resampled in world millimetres (1 pixel = `mm_per_px`)
//! through each volume's file affine (nearest voxel). The first volume is
//! drawn in grey with its window; the others are laid over it with their
//! transfer function's colour and opacity, and a label map (a segmented
//! chain's object-ID volume) with each visible object's colour, half
//! opaque, as 3D Slicer fills segments. Registration (`transform` nodes) is
//! not applied here; the 3D view applies it.
//!
//! Orientation follows the quick-look convention (neurological): axial seen
//! from above (anterior up, the patient's left on the left), coronal from
//! behind, sagittal from the patient's left (anterior on the left).

use crate::registry::presets::TfPoint;
use crate::volume::Volume;
use glam::{DMat4, DVec3, DVec4};
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    Axial,
    Coronal,
    Sagittal,
}

impl Axis {
    pub const ALL: [Axis; 3] = [Axis::Axial, Axis::Coronal, Axis::Sagittal];

    pub fn name(self) -> &'static str {
        match self {
            Axis::Axial => "axial",
            Axis::Coronal => "coronal",
            Axis::Sagittal => "sagittal",
        }
    }

    /// (image right, image down, normal) in world (RAS) directions.
    pub fn basis(self) -> (DVec3, DVec3, DVec3) {
        match self {
            Axis::Axial => (DVec3::X, -DVec3::Y, DVec3::Z),
            Axis::Coronal => (DVec3::X, -DVec3::Z, DVec3::Y),
            Axis::Sagittal => (-DVec3::Y, -DVec3::Z, DVec3::X),
        }
    }
}

/// One volume as a slice layer.
#[derive(Clone)]
pub struct Layer {
    pub volume: Arc<Volume>,
    /// (centre, width) in data units.
    pub window: (f64, f64),
    /// Overlay colours (ignored for the base layer, which is grey).
    pub tf: Option<Vec<TfPoint>>,
    pub visible: bool,
    /// A label map's colours instead of a window and table: the voxel's
    /// label, looked up here (labels not listed are not drawn).
    pub labels: Option<Vec<LabelColour>>,
    /// Registration: world ← the file's world (identity without `transform` nodes).
    pub registration: DMat4,
}

impl Layer {
    /// voxel ← world through the registration.
    pub fn voxel_from_world(&self) -> DMat4 {
        self.volume.world_to_voxel() * self.registration.inverse()
    }
}

/// The colour a range of labels is drawn in; `rgba[3]` is its opacity over
/// the layers below.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelColour {
    pub lo: u32,
    pub hi: u32,
    pub rgba: [f32; 4],
}

/// The colour of `label`, first listed range first.
fn label_colour(colours: &[LabelColour], label: f32) -> Option<[f32; 4]> {
    let l = label.round();
    if !(0.0..=u32::MAX as f32).contains(&l) {
        return None;
    }
    let l = l as u32;
    colours.iter().find(|c| (c.lo..=c.hi).contains(&l)).map(|c| c.rgba)
}

/// The world box every volume fits in (as its file places it).
pub fn bounds(vols: &[Arc<Volume>]) -> (DVec3, DVec3) {
    registered_bounds(vols.iter().map(|v| (v.as_ref(), DMat4::IDENTITY)))
}

/// The world box every layer fits in, through its registration.
pub fn layer_bounds(layers: &[Layer]) -> (DVec3, DVec3) {
    registered_bounds(layers.iter().map(|l| (l.volume.as_ref(), l.registration)))
}

/// The world box the volumes fit in, each through its registration (world ← file world).
pub fn registered_bounds<'a>(vols: impl Iterator<Item = (&'a Volume, DMat4)>) -> (DVec3, DVec3) {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for (v, registration) in vols {
        for c in 0..8 {
            let ijk = DVec4::new(
                if c & 1 == 0 { -0.5 } else { v.dims[0] as f64 - 0.5 },
                if c & 2 == 0 { -0.5 } else { v.dims[1] as f64 - 0.5 },
                if c & 4 == 0 { -0.5 } else { v.dims[2] as f64 - 0.5 },
                1.0,
            );
            let w = (registration * v.affine * ijk).truncate();
            lo = lo.min(w);
            hi = hi.max(w);
        }
    }
    if !lo.x.is_finite() {
        return (DVec3::splat(-100.0), DVec3::splat(100.0));
    }
    (lo, hi)
}

/// A slice image and how its pixels map to the world.
pub struct Slice {
    pub image: egui::ColorImage,
    /// World position of the top-left pixel's outer corner.
    pub origin: DVec3,
    pub mm_per_px: f64,
    pub axis: Axis,
}

impl Slice {
    /// World point at image position (pixels, fractional).
    pub fn world(&self, px: [f64; 2], through: DVec3) -> DVec3 {
        let (u, v, n) = self.axis.basis();
        let p = self.origin + u * px[0] * self.mm_per_px + v * px[1] * self.mm_per_px;
        // Keep the slice's own depth (the crosshair's coordinate along n).
        p - n * n.dot(p) + n * n.dot(through)
    }
    /// Image position (pixels) of a world point.
    pub fn pixel(&self, w: DVec3) -> [f64; 2] {
        let (u, v, _) = self.axis.basis();
        let d = w - self.origin;
        [u.dot(d) / self.mm_per_px, v.dot(d) / self.mm_per_px]
    }
}

/// Volume `v`'s value at world point `p` (nearest voxel; none outside).
pub(crate) fn sample(v: &Volume, w2v: &DMat4, p: DVec3) -> Option<f32> {
    let ijk = w2v.transform_point3(p);
    let (i, j, k) = (ijk.x.round(), ijk.y.round(), ijk.z.round());
    if i < 0.0 || j < 0.0 || k < 0.0 || i >= v.dims[0] as f64 || j >= v.dims[1] as f64 || k >= v.dims[2] as f64 {
        return None;
    }
    Some(v.value(i as usize, j as usize, k as usize, 0))
}

/// Resamples the slice of `axis` through `center`.
pub fn resample(layers: &[Layer], axis: Axis, center: DVec3, box_: (DVec3, DVec3), mm_per_px: f64) -> Slice {
    let (u, v, n) = axis.basis();
    let corners: Vec<DVec3> = (0..8)
        .map(|c| {
            DVec3::new(
                if c & 1 == 0 { box_.0.x } else { box_.1.x },
                if c & 2 == 0 { box_.0.y } else { box_.1.y },
                if c & 4 == 0 { box_.0.z } else { box_.1.z },
            )
        })
        .collect();
    let (umin, umax) = corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| (a.min(u.dot(*c)), b.max(u.dot(*c))));
    let (vmin, vmax) = corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| (a.min(v.dot(*c)), b.max(v.dot(*c))));
    let w = (((umax - umin) / mm_per_px).ceil() as usize).clamp(1, 1024);
    let h = (((vmax - vmin) / mm_per_px).ceil() as usize).clamp(1, 1024);
    let origin = u * umin + v * vmin + n * n.dot(center);
    let w2v: Vec<DMat4> = layers.iter().map(Layer::voxel_from_world).collect();
    let luts: Vec<Option<Vec<[f32; 4]>>> =
        layers.iter().map(|l| l.tf.as_ref().map(|p| crate::registry::presets::rasterize(p, 256))).collect();
    let mut pixels = vec![egui::Color32::BLACK; w * h];
    for y in 0..h {
        for x in 0..w {
            let p = origin + u * ((x as f64 + 0.5) * mm_per_px) + v * ((y as f64 + 0.5) * mm_per_px);
            let mut rgb = [0.0f32; 3];
            for (li, l) in layers.iter().enumerate() {
                if !l.visible {
                    continue;
                }
                let Some(val) = sample(&l.volume, &w2v[li], p) else { continue };
                if let Some(colours) = &l.labels {
                    if let Some(c) = label_colour(colours, val) {
                        for k in 0..3 {
                            rgb[k] = rgb[k] * (1.0 - c[3]) + c[k] * c[3];
                        }
                    }
                    continue;
                }
                let t = (((val as f64 - l.window.0) / l.window.1) + 0.5).clamp(0.0, 1.0) as f32;
                if li == 0 {
                    rgb = [t; 3];
                } else if let Some(lut) = &luts[li] {
                    let c = lut[((t * 255.0) as usize).min(255)];
                    // Overlays at least half opaque where the table shows them at all.
                    let a = if c[3] > 0.0 { c[3].max(0.5) } else { 0.0 };
                    for k in 0..3 {
                        rgb[k] = rgb[k] * (1.0 - a) + c[k] * a;
                    }
                }
            }
            pixels[y * w + x] = egui::Color32::from_rgb((rgb[0] * 255.0) as u8, (rgb[1] * 255.0) as u8, (rgb[2] * 255.0) as u8);
        }
    }
    Slice { image: egui::ColorImage::new([w, h], pixels), origin, mm_per_px, axis }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 9³ volume at 1 mm, centred on the origin, whose value is chosen per test.
    fn volume(f: impl Fn(DVec3) -> f32) -> Arc<Volume> {
        let n = 9usize;
        let affine = glam::DMat4::from_translation(DVec3::splat(-4.0));
        let mut v = Vec::new();
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    v.push(f(affine.transform_point3(DVec3::new(i as f64, j as f64, k as f64))));
                }
            }
        }
        Arc::new(Volume {
            source: "test".into(),
            dims: [n; 3],
            frames: 1,
            spacing: [1.0; 3],
            affine,
            voxels: crate::volume::Voxels::F32(v),
            slope: 1.0,
            intercept: 0.0,
            kind_hint: crate::volume::ModalityHint::Unknown,
            notices: Vec::new(),
            range_cache: Default::default(),
        })
    }

    fn brightness(s: &Slice, px: [usize; 2]) -> u8 {
        s.image.pixels[px[1] * s.image.size[0] + px[0]].r()
    }

    #[test]
    fn slices_follow_the_neurological_convention() {
        // Value rises towards +x (patient's right), +y (anterior) and +z (superior) in turn.
        for (axis, f, bright_at, dark_at) in [
            (Axis::Axial, Box::new(|p: DVec3| p.y as f32) as Box<dyn Fn(DVec3) -> f32>, "top", "bottom"),
            (Axis::Axial, Box::new(|p: DVec3| p.x as f32), "right", "left"),
            (Axis::Coronal, Box::new(|p: DVec3| p.z as f32), "top", "bottom"),
            (Axis::Sagittal, Box::new(|p: DVec3| p.y as f32), "left", "right"),
        ] {
            let v = volume(f);
            let layers =
                [Layer { volume: v.clone(), window: (0.0, 8.0), tf: None, visible: true, labels: None, registration: DMat4::IDENTITY }];
            let s = resample(&layers, axis, DVec3::ZERO, bounds(&[v]), 1.0);
            assert_eq!(s.image.size, [9, 9]);
            let at = |w: &str| match w {
                "top" => [4, 0],
                "bottom" => [4, 8],
                "left" => [0, 4],
                _ => [8, 4],
            };
            assert!(brightness(&s, at(bright_at)) > brightness(&s, at(dark_at)), "{axis:?}: brighter at the {bright_at}");
            // Pixel ↔ world round trip through the crosshair's depth.
            let w = s.world([2.5, 6.5], DVec3::ZERO);
            let p = s.pixel(w);
            assert!((p[0] - 2.5).abs() < 1e-9 && (p[1] - 6.5).abs() < 1e-9);
        }
    }

    /// A label map over a grey base: each listed label's colour blended at
    /// its opacity over the grey, unlisted labels (and the background)
    /// leave the grey as it is.
    #[test]
    fn label_maps_are_filled_with_their_object_colours() {
        let base = volume(|_| 4.0);
        // Label 2 on the left half (x < 0), 7 at x = 0, 9 on the right.
        let labels = volume(|p| {
            if p.x < -0.5 {
                2.0
            } else if p.x < 0.5 {
                7.0
            } else {
                9.0
            }
        });
        let colours =
            vec![LabelColour { lo: 2, hi: 2, rgba: [1.0, 0.0, 0.0, 0.5] }, LabelColour { lo: 5, hi: 8, rgba: [0.0, 0.0, 1.0, 1.0] }];
        let layers = [
            Layer { volume: base.clone(), window: (4.0, 8.0), tf: None, visible: true, labels: None, registration: DMat4::IDENTITY },
            Layer { volume: labels, window: (0.0, 1.0), tf: None, visible: true, labels: Some(colours), registration: DMat4::IDENTITY },
        ];
        let s = resample(&layers, Axis::Axial, DVec3::ZERO, bounds(&[base]), 1.0);
        let px = |x: usize| s.image.pixels[4 * s.image.size[0] + x];
        // The base alone is mid-grey: (4 − 4) / 8 + 0.5 = 0.5 → 127.
        let grey = (0.5f32 * 255.0) as u8;
        assert_eq!(px(8), egui::Color32::from_rgb(grey, grey, grey), "label 9 is not listed");
        assert_eq!(px(4), egui::Color32::from_rgb(0, 0, 255), "label 7 lies in 5..=8, fully opaque");
        let r = ((0.5f32 * 0.5 + 0.5) * 255.0) as u8;
        let gb = ((0.5f32 * 0.5) * 255.0) as u8;
        assert_eq!(px(0), egui::Color32::from_rgb(r, gb, gb), "label 2: red at half opacity over grey");
        assert_eq!(label_colour(&layers[1].labels.clone().unwrap(), -3.0), None, "negative values are no label");
    }
}

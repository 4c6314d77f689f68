//! The oracle's model of the peeling composites (`nodes/composite/
//! opacity_peeling.wgsl`, `skull_peeling.wgsl`, `clipped_skull_peeling.wgsl`
//! and the prelude's `skull_peel_step` and `polygon_contains`): the same
//! state machines, the same f32 arithmetic.

use super::{Params, f, u};
use crate::value::Typed;
use glam::{Vec2, Vec4};

/// Opacity correction for the sample distance (the prelude's `step_opacity`).
pub fn corrected(alpha: f32, step: f32, unit: f32) -> f32 {
    let a = alpha.clamp(0.0, 1.0);
    if a < 1.0 { 1.0 - (1.0 - a).powf(step / unit) } else { a }
}

/// Front-to-back "over" (the prelude's `composite_over`).
pub fn accumulate(acc: &mut Vec4, c: Vec4, a: f32) {
    *acc += (1.0 - acc.w) * (c.truncate() * a).extend(a);
}

pub struct OpacityPeeling {
    acc: Vec4,
    layer: u32,
    show: u32,
    high: f32,
    low: f32,
}

impl OpacityPeeling {
    pub fn new(p: &Params) -> OpacityPeeling {
        OpacityPeeling { acc: Vec4::ZERO, layer: 0, show: u(p, "layer"), high: f(p, "high"), low: f(p, "low") }
    }
    pub fn step(&mut self, c: Vec4, step: f32, unit: f32) -> bool {
        let a = corrected(c.w, step, unit);
        if self.acc.w > self.high && a < self.low {
            if self.layer == self.show {
                return false;
            }
            self.layer += 1;
            self.acc = Vec4::ZERO;
        }
        accumulate(&mut self.acc, c, a);
        true
    }
    pub fn finish(&self) -> Vec4 {
        if self.layer == self.show { self.acc } else { Vec4::ZERO }
    }
    /// The opacity of the layer being accumulated.
    pub fn alpha(&self) -> f32 {
        self.acc.w
    }
}

pub struct SkullPeeling {
    acc: Vec4,
    phase: u32,
    skin_index: u32,
    exit_index: u32,
    exit_acc: Vec4,
    bone_threshold: f32,
    skin_threshold: f32,
    t1: f32,
    t2: f32,
    ert: f32,
}

impl SkullPeeling {
    pub fn new(p: &Params) -> SkullPeeling {
        SkullPeeling {
            acc: Vec4::ZERO,
            phase: 0,
            skin_index: 0,
            exit_index: 0,
            exit_acc: Vec4::ZERO,
            bone_threshold: f(p, "bone_threshold"),
            skin_threshold: f(p, "skin_threshold"),
            t1: f(p, "t1"),
            t2: f(p, "t2"),
            ert: f(p, "ert"),
        }
    }
    /// One sample: colour `c` of sample number `index`, the CT value `bone`
    /// there; false ends the ray (the composite's early termination).
    pub fn step(&mut self, c: Vec4, index: u32, bone: f32, step: f32, unit: f32) -> bool {
        self.peel(c, index, bone, step, unit);
        !self.settled(index, step) || self.acc.w < self.ert
    }
    /// The state machine alone (the prelude's `skull_peel_step`), which the
    /// skull mask pass shares with the composite.
    pub fn peel(&mut self, c: Vec4, index: u32, bone: f32, step: f32, unit: f32) {
        let is_bone = bone > self.bone_threshold;
        if self.phase == 0 {
            if bone <= self.skin_threshold && !is_bone {
                accumulate(&mut self.acc, c, corrected(c.w, step, unit));
                return;
            }
            self.phase = 1;
            self.skin_index = index;
        }
        if self.phase == 1 {
            if self.t1 > 0.0 && (index - self.skin_index) as f32 * step > self.t1 {
                self.phase = 4;
            } else if is_bone {
                self.acc = Vec4::ZERO;
                self.phase = 2;
                return;
            }
        }
        if self.phase == 2 {
            if is_bone {
                return;
            }
            self.phase = 3;
            self.exit_index = index;
            self.exit_acc = self.acc;
        }
        if self.phase == 3 && is_bone && self.t2 > 0.0 && (index - self.exit_index) as f32 * step <= self.t2 {
            self.acc = self.exit_acc;
            self.phase = 2;
            return;
        }
        accumulate(&mut self.acc, c, corrected(c.w, step, unit));
    }
    /// Whether nothing can reset the accumulation any more, so early
    /// termination may end the ray (the prelude's `skull_peel_settled`):
    /// behind the bone once T₂ has passed (a bone within T₂ drops what was
    /// gathered since the exit), or with no bone in front (T₁).
    pub fn settled(&self, index: u32, step: f32) -> bool {
        self.phase == 4 || (self.phase == 3 && (self.t2 <= 0.0 || (index - self.exit_index) as f32 * step > self.t2))
    }
    /// The accumulated opacity so far.
    pub fn alpha(&self) -> f32 {
        self.acc.w
    }
    pub fn finish(&self) -> Vec4 {
        self.acc
    }
}

/// A `polygon` parameter's vertices (none when it is not one).
fn polygon<'a>(p: &'a Params, name: &str) -> &'a [[f32; 2]] {
    match p.get(name) {
        Some(Typed::Polygon(v)) => v,
        _ => &[],
    }
}

/// The prelude's `polygon_contains`: the even-odd rule at `pixel` (pixel
/// centres at +0.5) of an image of `size` pixels, in pixels, the crossing
/// compared without a division.
pub fn polygon_contains(poly: &[[f32; 2]], pixel: Vec2, size: Vec2) -> bool {
    let n = poly.len().min(crate::registry::POLYGON_MAX);
    if n < 3 {
        return false;
    }
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let a = Vec2::from(poly[i]) * size;
        let b = Vec2::from(poly[j]) * size;
        if (a.y > pixel.y) != (b.y > pixel.y) {
            let lhs = (pixel.x - a.x) * (b.y - a.y);
            let rhs = (b.x - a.x) * (pixel.y - a.y);
            if (b.y > a.y && lhs < rhs) || (b.y < a.y && lhs > rhs) {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Which of `composite.clipped_skull_peeling`'s three regions a pixel is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Region {
    /// Outside the incision: the `outside` colour, front to back.
    Skin,
    /// Inside the incision, outside the bone removal: `skull` from the first bone sample.
    Skull,
    /// Inside both: skull peeling of the combined colour.
    Brain,
}

/// The region of `pixel`: the bone removal counts only inside the incision.
pub fn region(p: &Params, pixel: Vec2, size: Vec2) -> Region {
    if !polygon_contains(polygon(p, "incision"), pixel, size) {
        Region::Skin
    } else if polygon_contains(polygon(p, "bone_removal"), pixel, size) {
        Region::Brain
    } else {
        Region::Skull
    }
}

pub struct ClippedSkullPeeling {
    region: Region,
    peel: SkullPeeling,
    acc: Vec4,
    on_bone: bool,
    bone_threshold: f32,
    ert: f32,
}

impl ClippedSkullPeeling {
    pub fn new(p: &Params, pixel: Vec2, size: Vec2) -> ClippedSkullPeeling {
        ClippedSkullPeeling {
            region: region(p, pixel, size),
            peel: SkullPeeling::new(p),
            acc: Vec4::ZERO,
            on_bone: false,
            bone_threshold: f(p, "bone_threshold"),
            ert: f(p, "ert"),
        }
    }
    /// One sample: the combined colour `c`, the `outside` and `skull` chain
    /// colours, the CT value `bone`.
    #[allow(clippy::too_many_arguments)]
    pub fn step(&mut self, c: Vec4, outside: Vec4, skull: Vec4, index: u32, bone: f32, step: f32, unit: f32) -> bool {
        let col = match self.region {
            Region::Brain => return self.peel.step(c, index, bone, step, unit),
            Region::Skin => outside,
            Region::Skull => {
                if !self.on_bone {
                    if bone <= self.bone_threshold {
                        return true;
                    }
                    self.on_bone = true;
                }
                skull
            }
        };
        accumulate(&mut self.acc, col, corrected(col.w, step, unit));
        self.acc.w < self.ert
    }
    pub fn finish(&self) -> Vec4 {
        if self.region == Region::Brain { self.peel.finish() } else { self.acc }
    }
    /// The opacity accumulated so far in this pixel's region.
    pub fn alpha(&self) -> f32 {
        if self.region == Region::Brain { self.peel.alpha() } else { self.acc.w }
    }
}

//! The oracle's model of the peeling composites (`nodes/composite/
//! opacity_peeling.wgsl`, `skull_peeling.wgsl`): the same state machines,
//! the same f32 arithmetic.

use super::{Params, f, u};
use glam::Vec4;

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
    /// One sample: colour `c` of sample number `index`, the CT value `bone` there.
    pub fn step(&mut self, c: Vec4, index: u32, bone: f32, step: f32, unit: f32) -> bool {
        let is_bone = bone > self.bone_threshold;
        if self.phase == 0 {
            if bone <= self.skin_threshold && !is_bone {
                accumulate(&mut self.acc, c, corrected(c.w, step, unit));
                return true;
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
                return true;
            }
        }
        if self.phase == 2 {
            if is_bone {
                return true;
            }
            self.phase = 3;
            self.exit_index = index;
            self.exit_acc = self.acc;
        }
        if self.phase == 3 && is_bone && self.t2 > 0.0 && (index - self.exit_index) as f32 * step <= self.t2 {
            self.acc = self.exit_acc;
            self.phase = 2;
            return true;
        }
        accumulate(&mut self.acc, c, corrected(c.w, step, unit));
        // Early termination only where nothing can reset the accumulation any
        // more: behind the bone once T₂ has passed (a bone within T₂ drops
        // what was gathered since the exit), or with no bone in front (T₁).
        let settled = self.phase == 4 || (self.phase == 3 && (self.t2 <= 0.0 || (index - self.exit_index) as f32 * step > self.t2));
        !settled || self.acc.w < self.ert
    }
    pub fn finish(&self) -> Vec4 {
        self.acc
    }
}

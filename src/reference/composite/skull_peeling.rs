//! `composite.skull_peeling` (nodes/composite/skull_peeling.wgsl and the
//! prelude's `skull_peel_step` / `skull_peel_settled`): Beyer §5.2 — a CT
//! decides skin and bone; the accumulation resets at the first bone and
//! starts again behind it (T₁: no bone within T₁ of the skin keeps what is
//! there; T₂: a bone again within T₂ of the exit drops what came between).
//! The state machine is shared with `pass.skull_mask`.

use crate::reference::params::{NodeCtx, NodeParams};
use crate::reference::prelude::{FieldRef, accumulate, corrected, field_value};
use crate::reference::stages::{Composite, CompositeInputs, CompositeRay, Result, Step};
use glam::{Vec2, Vec4};

/// The thresholds and extensions of skull peeling.
#[derive(Clone, Copy)]
pub struct Peel {
    pub bone_threshold: f32,
    pub skin_threshold: f32,
    pub t1: f32,
    pub t2: f32,
}

impl Peel {
    pub fn decode(p: &NodeParams) -> Result<Peel> {
        Ok(Peel { bone_threshold: p.f32("bone_threshold")?, skin_threshold: p.f32("skin_threshold")?, t1: p.f32("t1")?, t2: p.f32("t2")? })
    }
}

/// One ray's skull peeling.
pub struct SkullPeeling {
    p: Peel,
    acc: Vec4,
    phase: u32,
    skin_index: u32,
    exit_index: u32,
    exit_acc: Vec4,
}

impl SkullPeeling {
    pub fn new(p: Peel) -> SkullPeeling {
        SkullPeeling { p, acc: Vec4::ZERO, phase: 0, skin_index: 0, exit_index: 0, exit_acc: Vec4::ZERO }
    }
    /// One sample: colour `c` of sample number `index`, the CT value `bone`
    /// there; false ends the ray (the composite's early termination at `ert`).
    pub fn step(&mut self, c: Vec4, index: u32, bone: f32, step: f32, unit: f32, ert: f32) -> bool {
        self.peel(c, index, bone, step, unit);
        !self.settled(index, step) || self.acc.w < ert
    }
    /// The state machine alone (the prelude's `skull_peel_step`), which the
    /// skull mask pass shares with the composite.
    pub fn peel(&mut self, c: Vec4, index: u32, bone: f32, step: f32, unit: f32) {
        let is_bone = bone > self.p.bone_threshold;
        if self.phase == 0 {
            if bone <= self.p.skin_threshold && !is_bone {
                accumulate(&mut self.acc, c, corrected(c.w, step, unit));
                return;
            }
            self.phase = 1;
            self.skin_index = index;
        }
        if self.phase == 1 {
            if self.p.t1 > 0.0 && (index - self.skin_index) as f32 * step > self.p.t1 {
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
        if self.phase == 3 && is_bone && self.p.t2 > 0.0 && (index - self.exit_index) as f32 * step <= self.p.t2 {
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
        self.phase == 4 || (self.phase == 3 && (self.p.t2 <= 0.0 || (index - self.exit_index) as f32 * step > self.p.t2))
    }
    /// The accumulated opacity so far.
    pub fn alpha(&self) -> f32 {
        self.acc.w
    }
    pub fn finish(&self) -> Vec4 {
        self.acc
    }
}

/// The CT value at the sample (the composite's `bone` input).
pub fn bone_at(bone: &FieldRef, s: &Step) -> f32 {
    field_value(bone, s.pos, s.sample)
}

struct SkullPeelingComposite {
    peel: Peel,
    ert: f32,
    bone: FieldRef,
}

pub fn build(n: &NodeCtx, inputs: CompositeInputs) -> Result<Box<dyn Composite>> {
    let bone = *inputs.fields.first().ok_or_else(|| n.inputs_error("its `bone` input is not a planned field"))?;
    Ok(Box::new(SkullPeelingComposite { peel: Peel::decode(&n.params)?, ert: n.params.f32("ert")?, bone }))
}

impl Composite for SkullPeelingComposite {
    fn begin(&self, _: Vec2, _: Vec2) -> Box<dyn CompositeRay + '_> {
        Box::new(Ray { c: self, state: SkullPeeling::new(self.peel) })
    }
}

struct Ray<'a> {
    c: &'a SkullPeelingComposite,
    state: SkullPeeling,
}

impl CompositeRay for Ray<'_> {
    fn step(&mut self, s: &Step) -> bool {
        self.state.step(s.colour, s.index, bone_at(&self.c.bone, s), s.step, s.opacity_unit, self.c.ert)
    }
    fn finish(&mut self) -> Vec4 {
        self.state.finish()
    }
    fn accumulated(&self) -> Option<f32> {
        Some(self.state.alpha())
    }
}

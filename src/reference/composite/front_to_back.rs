//! `composite.front_to_back` (nodes/composite/front_to_back.wgsl):
//! emission–absorption front to back with opacity correction and early ray
//! termination at `ert`; two-level for segmented chains — consecutive
//! samples of one object are a segment, and a MIP object's segment adds
//! its maximum-value sample's colour once, at its end.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{accumulate, corrected};
use crate::reference::stages::{Composite, CompositeInputs, CompositeRay, Hit, Result, Step};
use glam::{Vec2, Vec4};

struct FrontToBack {
    ert: f32,
}

pub fn build(n: &NodeCtx, _: CompositeInputs) -> Result<Box<dyn Composite>> {
    Ok(Box::new(FrontToBack { ert: n.params.f32("ert")? }))
}

impl Composite for FrontToBack {
    fn begin(&self, _: Vec2, _: Vec2) -> Box<dyn CompositeRay + '_> {
        Box::new(TwoLevel { ert: self.ert, ..TwoLevel::default() })
    }
}

/// One ray's state: the accumulation, and the open segment.
#[derive(Default)]
struct TwoLevel {
    ert: f32,
    acc: Vec4,
    seg: u32,
    mip: bool,
    best: Vec4,
    best_value: f32,
}

impl TwoLevel {
    fn close(&mut self) {
        if self.mip {
            let a = self.best.w.clamp(0.0, 1.0);
            accumulate(&mut self.acc, self.best, a);
        }
        self.mip = false;
    }
}

impl CompositeRay for TwoLevel {
    fn step(&mut self, s: &Step) -> bool {
        let (c, hit): (Vec4, Hit) = (s.colour, s.hit);
        if hit.id != self.seg {
            self.close();
            self.seg = hit.id;
        }
        if hit.mip {
            if !self.mip || hit.value > self.best_value {
                self.best = c;
                self.best_value = hit.value;
            }
            self.mip = true;
            return true;
        }
        accumulate(&mut self.acc, c, corrected(c.w, s.step, s.opacity_unit));
        self.acc.w < self.ert
    }
    fn finish(&mut self) -> Vec4 {
        self.close();
        self.acc
    }
    fn accumulated(&self) -> Option<f32> {
        Some(self.acc.w)
    }
}

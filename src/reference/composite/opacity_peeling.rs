//! `composite.opacity_peeling` (nodes/composite/opacity_peeling.wgsl):
//! front to back in layers — once the accumulated opacity passes `high` and
//! a sample is below `low`, a new layer starts; layer `layer` shows.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{accumulate, corrected};
use crate::reference::stages::{Composite, CompositeInputs, CompositeRay, Result, Step};
use glam::{Vec2, Vec4};

#[derive(Clone, Copy)]
struct OpacityPeeling {
    show: u32,
    high: f32,
    low: f32,
}

pub fn build(n: &NodeCtx, _: CompositeInputs) -> Result<Box<dyn Composite>> {
    let p = &n.params;
    Ok(Box::new(OpacityPeeling { show: p.u32("layer")?, high: p.f32("high")?, low: p.f32("low")? }))
}

impl Composite for OpacityPeeling {
    fn begin(&self, _: Vec2, _: Vec2) -> Box<dyn CompositeRay + '_> {
        Box::new(Layers { p: *self, acc: Vec4::ZERO, layer: 0 })
    }
}

struct Layers {
    p: OpacityPeeling,
    acc: Vec4,
    layer: u32,
}

impl CompositeRay for Layers {
    fn step(&mut self, s: &Step) -> bool {
        let c = s.colour;
        let a = corrected(c.w, s.step, s.opacity_unit);
        if self.acc.w > self.p.high && a < self.p.low {
            if self.layer == self.p.show {
                return false;
            }
            self.layer += 1;
            self.acc = Vec4::ZERO;
        }
        accumulate(&mut self.acc, c, a);
        true
    }
    fn finish(&mut self) -> Vec4 {
        if self.layer == self.p.show { self.acc } else { Vec4::ZERO }
    }
    /// The opacity of the layer being accumulated.
    fn accumulated(&self) -> Option<f32> {
        Some(self.acc.w)
    }
}

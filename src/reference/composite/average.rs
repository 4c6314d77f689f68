//! `composite.average` (nodes/composite/average.wgsl): the mean
//! premultiplied colour of the samples inside some chain.

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Composite, CompositeInputs, CompositeRay, PickRule, Result, Step};
use glam::{Vec2, Vec4};

struct Average;

pub fn build(_: &NodeCtx, _: CompositeInputs) -> Result<Box<dyn Composite>> {
    Ok(Box::new(Average))
}

impl Composite for Average {
    fn begin(&self, _: Vec2, _: Vec2) -> Box<dyn CompositeRay + '_> {
        Box::new(Mean { sum: Vec4::ZERO, n: 0.0 })
    }
    fn pick_rule(&self) -> PickRule {
        PickRule::FirstOpaque
    }
}

struct Mean {
    sum: Vec4,
    n: f32,
}

impl CompositeRay for Mean {
    fn step(&mut self, s: &Step) -> bool {
        if s.inside > 0 {
            self.sum += (s.colour.truncate() * s.colour.w).extend(s.colour.w);
            self.n += 1.0;
        }
        true
    }
    fn finish(&mut self) -> Vec4 {
        if self.n > 0.0 { self.sum / self.n } else { Vec4::ZERO }
    }
}

//! `composite.mip` (nodes/composite/mip.wgsl): the per-channel maximum of
//! the premultiplied colours of the samples inside some chain.

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Composite, CompositeInputs, CompositeRay, PickRule, Result, Step};
use glam::{Vec2, Vec4};

struct Mip;

pub fn build(_: &NodeCtx, _: CompositeInputs) -> Result<Box<dyn Composite>> {
    Ok(Box::new(Mip))
}

impl Composite for Mip {
    fn begin(&self, _: Vec2, _: Vec2) -> Box<dyn CompositeRay + '_> {
        Box::new(Brightest(Vec4::ZERO))
    }
    fn pick_rule(&self) -> PickRule {
        PickRule::Brightest
    }
}

struct Brightest(Vec4);

impl CompositeRay for Brightest {
    fn step(&mut self, s: &Step) -> bool {
        if s.inside > 0 {
            self.0 = self.0.max((s.colour.truncate() * s.colour.w).extend(s.colour.w));
        }
        true
    }
    fn finish(&mut self) -> Vec4 {
        self.0
    }
}

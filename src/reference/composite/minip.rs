//! `composite.minip` (nodes/composite/minip.wgsl): the per-channel minimum
//! of the premultiplied colours of the samples inside some chain (clear
//! where the ray meets none).

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Composite, CompositeInputs, CompositeRay, PickRule, Result, Step};
use glam::{Vec2, Vec4};

struct Minip;

pub fn build(_: &NodeCtx, _: CompositeInputs) -> Result<Box<dyn Composite>> {
    Ok(Box::new(Minip))
}

impl Composite for Minip {
    fn begin(&self, _: Vec2, _: Vec2) -> Box<dyn CompositeRay + '_> {
        Box::new(Darkest { low: Vec4::ONE, seen: false })
    }
    fn pick_rule(&self) -> PickRule {
        PickRule::Darkest
    }
}

struct Darkest {
    low: Vec4,
    seen: bool,
}

impl CompositeRay for Darkest {
    fn step(&mut self, s: &Step) -> bool {
        if s.inside > 0 {
            self.low = self.low.min((s.colour.truncate() * s.colour.w).extend(s.colour.w));
            self.seen = true;
        }
        true
    }
    fn finish(&mut self) -> Vec4 {
        if self.seen { self.low } else { Vec4::ZERO }
    }
}

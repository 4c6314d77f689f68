//! `composite.first_hit` (nodes/composite/first_hit.wgsl): the colour,
//! made opaque, of the first sample at least `threshold` opaque.

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Composite, CompositeInputs, CompositeRay, PickRule, Result, Step};
use glam::{Vec2, Vec4};

struct FirstHit {
    threshold: f32,
}

pub fn build(n: &NodeCtx, _: CompositeInputs) -> Result<Box<dyn Composite>> {
    Ok(Box::new(FirstHit { threshold: n.params.f32("threshold")? }))
}

impl Composite for FirstHit {
    fn begin(&self, _: Vec2, _: Vec2) -> Box<dyn CompositeRay + '_> {
        Box::new(Hit { threshold: self.threshold, hit: Vec4::ZERO })
    }
    fn pick_rule(&self) -> PickRule {
        PickRule::FirstHit
    }
}

struct Hit {
    threshold: f32,
    hit: Vec4,
}

impl CompositeRay for Hit {
    fn step(&mut self, s: &Step) -> bool {
        let c = s.colour;
        if c.w >= self.threshold && c.w > 0.0 {
            self.hit = c.truncate().extend(1.0);
            false
        } else {
            true
        }
    }
    fn finish(&mut self) -> Vec4 {
        self.hit
    }
    fn has_hit(&self) -> bool {
        self.hit.w > 0.0
    }
}

//! A traced ray, for picking: every composited sample of one pixel's ray
//! with the opacity accumulated after it, and the rule by which the
//! composite makes the pixel's colour from them.

use super::stages::{CompositeRay, PickRule};
use glam::{Vec3, Vec4};

/// One composited sample of a traced ray.
pub struct TraceStep {
    pub pos: Vec3,
    /// The sample's combined colour.
    pub colour: Vec4,
    /// The composite's accumulated opacity after it (accumulating kinds).
    pub accumulated: Option<f32>,
}

#[derive(Default)]
pub struct Trace {
    pub steps: Vec<TraceStep>,
    /// Set by a first-hit composite: where it stopped.
    pub first_hit: Option<Vec3>,
    /// Inside a lens: where its focal ray found the sample it shows.
    pub lens_hit: Option<Vec3>,
    /// How the composite makes the pixel (set as steps are recorded).
    pub rule: PickRule,
}

impl Trace {
    pub fn pick(&self) -> Option<Vec3> {
        if self.lens_hit.is_some() {
            return self.lens_hit;
        }
        let at = |i: Option<usize>| i.map(|i| self.steps[i].pos);
        let best = |better: fn(f32, f32) -> bool| {
            let mut best: Option<usize> = None;
            for (i, s) in self.steps.iter().enumerate().filter(|(_, s)| s.colour.w > 0.0) {
                if best.is_none_or(|b| better(s.colour.w, self.steps[b].colour.w)) {
                    best = Some(i);
                }
            }
            at(best)
        };
        match self.rule {
            PickRule::Brightest => best(|a, b| a > b),
            PickRule::Darkest => best(|a, b| a < b),
            PickRule::FirstOpaque => at(self.steps.iter().position(|s| s.colour.w > 0.0)),
            PickRule::FirstHit => self.first_hit,
            PickRule::HalfOpacity => {
                let last = self.steps.last()?.accumulated?;
                if last <= 0.0 {
                    return None;
                }
                let half = 0.5 * last;
                let mut below = true;
                let mut pick = None;
                for s in &self.steps {
                    let a = s.accumulated.unwrap_or(0.0);
                    if below && a >= half {
                        pick = Some(s.pos);
                    }
                    below = a < half;
                }
                pick
            }
        }
    }
}

impl Trace {
    /// Records a composited sample (`comp`: the composite after it).
    pub fn record(&mut self, comp: &dyn CompositeRay, rule: PickRule, pos: Vec3, colour: Vec4) {
        if comp.has_hit() && self.first_hit.is_none() {
            self.first_hit = Some(pos);
        }
        self.rule = rule;
        self.steps.push(TraceStep { pos, colour, accumulated: comp.accumulated() });
    }
}

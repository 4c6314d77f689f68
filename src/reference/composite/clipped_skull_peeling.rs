//! `composite.clipped_skull_peeling` (nodes/composite/clipped_skull_peeling.wgsl):
//! Beyer §5.2's skin incision and bone removal — two screen-space polygons
//! pick per pixel the `outside` colour (scalp), the `skull` colour from the
//! first bone sample on, or skull peeling of the combined colour.

use super::skull_peeling::{Peel, SkullPeeling, bone_at};
use crate::reference::params::NodeCtx;
use crate::reference::prelude::{FieldRef, accumulate, corrected, polygon_contains};
use crate::reference::stages::{Composite, CompositeInputs, CompositeRay, Result, Step};
use glam::{Vec2, Vec4};

/// Which of the three regions a pixel is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Region {
    /// Outside the incision: the `outside` colour, front to back.
    Skin,
    /// Inside the incision, outside the bone removal: `skull` from the first bone sample.
    Skull,
    /// Inside both: skull peeling of the combined colour.
    Brain,
}

struct ClippedSkullPeeling {
    peel: Peel,
    ert: f32,
    incision: Vec<[f32; 2]>,
    bone_removal: Vec<[f32; 2]>,
    bone: FieldRef,
    /// The chains of the `outside` and `skull` inputs (port-name order).
    chains: Vec<usize>,
}

pub fn build(n: &NodeCtx, inputs: CompositeInputs) -> Result<Box<dyn Composite>> {
    let p = &n.params;
    let bone = *inputs.fields.first().ok_or_else(|| n.inputs_error("its `bone` input is not a planned field"))?;
    Ok(Box::new(ClippedSkullPeeling {
        peel: Peel::decode(p)?,
        ert: p.f32("ert")?,
        incision: p.polygon("incision")?,
        bone_removal: p.polygon("bone_removal")?,
        bone,
        chains: inputs.chains,
    }))
}

impl ClippedSkullPeeling {
    /// The region of `pixel`: the bone removal counts only inside the incision.
    fn region(&self, pixel: Vec2, size: Vec2) -> Region {
        if !polygon_contains(&self.incision, pixel, size) {
            Region::Skin
        } else if polygon_contains(&self.bone_removal, pixel, size) {
            Region::Brain
        } else {
            Region::Skull
        }
    }
}

impl Composite for ClippedSkullPeeling {
    fn begin(&self, pixel: Vec2, size: Vec2) -> Box<dyn CompositeRay + '_> {
        Box::new(Ray { c: self, region: self.region(pixel, size), peel: SkullPeeling::new(self.peel), acc: Vec4::ZERO, on_bone: false })
    }
}

struct Ray<'a> {
    c: &'a ClippedSkullPeeling,
    region: Region,
    peel: SkullPeeling,
    acc: Vec4,
    on_bone: bool,
}

impl CompositeRay for Ray<'_> {
    fn step(&mut self, s: &Step) -> bool {
        let chain = |k: usize| self.c.chains.get(k).and_then(|c| s.chains.get(*c)).copied().unwrap_or(Vec4::ZERO);
        let bone = bone_at(&self.c.bone, s);
        let col = match self.region {
            Region::Brain => return self.peel.step(s.colour, s.index, bone, s.step, s.opacity_unit, self.c.ert),
            Region::Skin => chain(0),
            Region::Skull => {
                if !self.on_bone {
                    if bone <= self.c.peel.bone_threshold {
                        return true;
                    }
                    self.on_bone = true;
                }
                chain(1)
            }
        };
        accumulate(&mut self.acc, col, corrected(col.w, s.step, s.opacity_unit));
        self.acc.w < self.c.ert
    }
    fn finish(&mut self) -> Vec4 {
        if self.region == Region::Brain { self.peel.finish() } else { self.acc }
    }
    /// The opacity accumulated so far in this pixel's region.
    fn accumulated(&self) -> Option<f32> {
        Some(if self.region == Region::Brain { self.peel.alpha() } else { self.acc.w })
    }
}

//! `pass.skull_mask` (nodes/pass/skull_mask.wgsl): per capture pixel, the
//! ray parameter of the first MR sample ≥ `tissue` that skull peeling keeps
//! (the state machine of `composite.skull_peeling`); the generic volume pass
//! (`super::super::volume_pass`) voxelizes those depths.

use crate::reference::ReferenceError;
use crate::reference::composite::skull_peeling::{Peel, SkullPeeling};
use crate::reference::params::NodeCtx;
use crate::reference::prelude::{FieldRef, FrameCtx, Ivs, Ray, Sampler, T_FAR, field_value};
use crate::reference::stages::{PassDepth, Result};
use glam::Vec4;
use std::collections::BTreeMap;

struct SkullMask {
    node: u32,
    peel: Peel,
    tissue: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn PassDepth>> {
    Ok(Box::new(SkullMask { node: n.node(), peel: Peel::decode(&n.params)?, tissue: n.params.f32("tissue")? }))
}

impl PassDepth for SkullMask {
    fn depth(&self, ray: &Ray, ivs: &Ivs, fields: &BTreeMap<String, FieldRef>, fr: &FrameCtx, unit: f32, sample: Sampler) -> Result<f32> {
        let (Some(bone), Some(mr)) = (fields.get("bone"), fields.get("mr")) else {
            return Err(ReferenceError::Inputs {
                node: self.node,
                kind: "pass.skull_mask".into(),
                message: "needs its bone and mr inputs".into(),
            });
        };
        let (origin, dir, step) = (ray.origin, ray.dir, fr.step);
        let mut st = SkullPeeling::new(self.peel);
        let mut first = T_FAR;
        let mut index = 0u32;
        for &(a, b) in &ivs.0 {
            let mut k = 0u32;
            loop {
                let t = a + (k as f32 + 0.5) * step;
                if t > b || index >= fr.max_samples {
                    break;
                }
                let pos = origin + t * dir;
                let c = Vec4::new(1.0, 1.0, 1.0, if field_value(mr, pos, sample) >= self.tissue { 1.0 } else { 0.0 });
                let before = st.alpha();
                st.peel(c, index, field_value(bone, pos, sample), step, unit);
                if st.alpha() <= 0.0 {
                    first = T_FAR;
                } else if before <= 0.0 {
                    first = t;
                }
                // Behind the peel, past T₂: nothing later resets it.
                if st.alpha() > 0.0 && st.settled(index, step) {
                    return Ok(first);
                }
                k += 1;
                index += 1;
            }
        }
        Ok(if st.alpha() > 0.0 { first } else { T_FAR })
    }
}

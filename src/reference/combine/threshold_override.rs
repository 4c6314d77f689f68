//! `combine.threshold_override` (nodes/combine/threshold_override.wgsl):
//! where one input (DSA) is more opaque than `level` it alone shows;
//! elsewhere the others blend.

use super::linear::blend;
use crate::reference::params::NodeCtx;
use crate::reference::stages::{Combine, Result};
use glam::Vec4;

struct ThresholdOverride {
    /// 1-based input that overrides.
    input: u32,
    level: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Combine>> {
    Ok(Box::new(ThresholdOverride { input: n.params.u32("override_input")?, level: n.params.f32("level")? }))
}

impl Combine for ThresholdOverride {
    fn combine(&self, cs: &[Vec4]) -> Vec4 {
        let k = (self.input.max(1) as usize).min(cs.len()) - 1;
        if cs[k].w > self.level { cs[k] } else { blend(cs, Some(k), None) }
    }
}

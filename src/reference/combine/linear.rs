//! `combine.linear` (nodes/combine/linear.wgsl): opacity-weighted average
//! of the chains' colours, each opacity scaled by its weight (inputs past
//! the fourth weigh 1); the opacities add up, capped at 1.

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Combine, Result};
use glam::{Vec3, Vec4};

struct Linear {
    weights: Vec4,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Combine>> {
    Ok(Box::new(Linear { weights: n.params.vec4("weights")? }))
}

impl Combine for Linear {
    fn combine(&self, cs: &[Vec4]) -> Vec4 {
        blend(cs, None, Some(self.weights))
    }
}

/// The opacity-weighted blend of `cs`, leaving out input `skip` — the
/// loop `linear.wgsl` and `threshold_override.wgsl` both write (weights 1
/// where none are given).
pub fn blend(cs: &[Vec4], skip: Option<usize>, weights: Option<Vec4>) -> Vec4 {
    let mut rgb = Vec3::ZERO;
    let mut alpha = 0.0;
    for (i, col) in cs.iter().enumerate() {
        if Some(i) == skip {
            continue;
        }
        let wgt = match weights {
            Some(w) if i < 4 => w[i],
            _ => 1.0,
        };
        let ai = col.w * wgt;
        rgb += col.truncate() * ai;
        alpha += ai;
    }
    if alpha <= 0.0 { Vec4::ZERO } else { (rgb / alpha).extend(alpha.min(1.0)) }
}

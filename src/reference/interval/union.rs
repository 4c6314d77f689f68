//! `interval.union` (nodes/interval/union.wgsl): what either of two interval
//! nodes keeps (each applied to the same incoming intervals).

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{Ivs, Ray};
use crate::reference::stages::{Interval, IntervalArg, IntervalCtx, Result};

struct Union {
    node: u32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Interval>> {
    Ok(Box::new(Union { node: n.node() }))
}

impl Interval for Union {
    fn interval(&self, _: &Ray, ivs: &Ivs, args: &[IntervalArg], _: &IntervalCtx) -> Result<Ivs> {
        match args {
            [IntervalArg::Intervals(a), IntervalArg::Intervals(b)] => Ok(ivs.intersect(&a.union(b))),
            _ => Err(crate::reference::ReferenceError::Inputs {
                node: self.node,
                kind: "interval.union".into(),
                message: "its inputs `a` and `b` must be interval nodes".into(),
            }),
        }
    }
}

//! `classify.smooth_boundaries` (nodes/classify/smooth_boundaries.wgsl):
//! [`super::objects`] with Beyer §5.5's search along ± the gradient and
//! eq. 1 for boundary samples, while `enabled`.

use super::objects::objects_model;
use crate::reference::params::NodeCtx;
use crate::reference::stages::{Classify, Result};

pub fn build(n: &NodeCtx) -> Result<Box<dyn Classify>> {
    Ok(Box::new(objects_model(n, n.params.bool("enabled")?)?))
}

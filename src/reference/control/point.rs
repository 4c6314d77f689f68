//! `control.point` (no body): a focus point other nodes read as a `Point`.

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Extra, Result};

pub fn build(n: &NodeCtx) -> Result<Extra> {
    Ok(Extra::Point(n.params.vec3("pos")?))
}

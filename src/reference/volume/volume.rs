//! `volume` (nodes/volume/volume.toml, no body: the compiler generates its
//! sampling): how the chains sample it.

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Result, VolumeSettings};

pub fn build(n: &NodeCtx) -> Result<VolumeSettings> {
    Ok(VolumeSettings { nearest: n.params.u32("interpolation")? == 1 })
}

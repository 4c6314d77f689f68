//! Models of the interval kinds (`nodes/interval/`): each restricts a
//! chain's sampling intervals along the ray.

pub mod r#box;
pub mod convex;
pub mod curvilinear_crop;
pub mod cvr;
pub mod idvr_frustum;
pub mod plane;
pub mod sphere;
pub mod union;

use super::error::{ReferenceError, Result};
use super::prelude::FieldRef;
use super::stages::IntervalArg;

/// The field input an interval body reads (its only field port, `port`).
fn field_arg<'a>(args: &'a [IntervalArg], node: u32, kind: &str, port: &str) -> Result<&'a FieldRef> {
    args.iter().find_map(|a| if let IntervalArg::Field(f) = a { Some(f) } else { None }).ok_or_else(|| ReferenceError::Inputs {
        node,
        kind: kind.into(),
        message: format!("its `{port}` input is not a planned field"),
    })
}

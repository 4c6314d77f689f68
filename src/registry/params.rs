//! Parameter and resource declarations of a node kind: each parameter's
//! type, default, range and unit, and how a graph file's value is checked
//! against it; each LUT resource and the atlas rows it takes.

use super::presets::TfSource;
use crate::value::{Typed, Value, tf_points};

/// The most vertices a `polygon` parameter holds (the uniform's fixed capacity).
pub const POLYGON_MAX: usize = crate::limits::MAX_POLYGON_VERTICES;

#[derive(Debug, Clone, PartialEq)]
pub struct ParamSpec {
    pub name: String,
    pub ty: ParamType,
    pub default: Option<Value>,
    pub range: Option<(f64, f64)>,
    pub unit: Option<String>,
    pub doc: String,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ParamType {
    F32,
    I32,
    U32,
    Bool,
    Vec2,
    Vec3,
    Vec4,
    Mat4,
    Enum(Vec<String>),
    /// A transfer function: a colour-map or preset name, or [x, r, g, b, a] points.
    Tf,
    /// A 2D transfer function over (value, gradient magnitude): boxes
    /// [x0, x1, g0, g1, r, g, b, a] in [0, 1]².
    Tf2d,
    /// A screen-space polygon: up to [`POLYGON_MAX`] [x, y] vertices in
    /// normalized image coordinates ([0, 1]², y down), or none (an empty
    /// list: the region is unused). The body sees the prelude's `Polygon`.
    Polygon,
    /// A list of segmented objects (labels → volume, transfer function,
    /// mode, clip box…), lowered to the prelude's `ObjectTable` uniform and
    /// an `objects` resource's atlas rows; see [`crate::value::objects`].
    Objects,
    /// A file, relative to the graph file.
    Path,
    Str,
}

impl ParamType {
    pub(super) fn parse(name: &str, choices: Option<Vec<String>>) -> Result<ParamType, String> {
        Ok(match name {
            "f32" => ParamType::F32,
            "i32" => ParamType::I32,
            "u32" => ParamType::U32,
            "bool" => ParamType::Bool,
            "vec2f" => ParamType::Vec2,
            "vec3f" => ParamType::Vec3,
            "vec4f" => ParamType::Vec4,
            "mat4x4f" => ParamType::Mat4,
            "enum" => match choices {
                Some(c) if !c.is_empty() => ParamType::Enum(c),
                _ => return Err("an enum parameter needs a non-empty `choices` list".into()),
            },
            "tf" => ParamType::Tf,
            "tf2d" => ParamType::Tf2d,
            "polygon" => ParamType::Polygon,
            "objects" => ParamType::Objects,
            "path" => ParamType::Path,
            "string" => ParamType::Str,
            other => {
                return Err(format!(
                    "unknown parameter type `{other}` (expected f32, i32, u32, bool, vec2f, vec3f, vec4f, mat4x4f, enum, tf, tf2d, polygon, objects, path or string)"
                ));
            }
        })
    }

    /// The WGSL type of this parameter in the node's `Params` struct; `None`
    /// for parameters that are not uniforms (tf, path, string).
    pub fn wgsl(&self) -> Option<&'static str> {
        Some(match self {
            ParamType::F32 => "f32",
            ParamType::I32 => "i32",
            ParamType::U32 | ParamType::Bool | ParamType::Enum(_) => "u32",
            ParamType::Vec2 => "vec2f",
            ParamType::Vec3 => "vec3f",
            ParamType::Vec4 => "vec4f",
            ParamType::Mat4 => "mat4x4f",
            ParamType::Polygon => "Polygon",
            ParamType::Objects => "ObjectTable",
            ParamType::Tf | ParamType::Tf2d | ParamType::Path | ParamType::Str => return None,
        })
    }

    pub fn describe(&self) -> String {
        match self {
            ParamType::F32 => "a number (f32)".into(),
            ParamType::I32 => "an integer (i32)".into(),
            ParamType::U32 => "a non-negative integer (u32)".into(),
            ParamType::Bool => "true or false".into(),
            ParamType::Vec2 => "a list of 2 numbers".into(),
            ParamType::Vec3 => "a list of 3 numbers".into(),
            ParamType::Vec4 => "a list of 4 numbers".into(),
            ParamType::Mat4 => "a 4x4 matrix (16 numbers, row by row)".into(),
            ParamType::Enum(c) => format!("one of {}", c.iter().map(|c| format!("\"{c}\"")).collect::<Vec<_>>().join(", ")),
            ParamType::Tf => "a colour-map or preset name, or a list of [x, r, g, b, a] points".into(),
            ParamType::Tf2d => "a list of [x0, x1, g0, g1, r, g, b, a] boxes".into(),
            ParamType::Polygon => {
                format!(
                    "a polygon: a list of 3 to {POLYGON_MAX} [x, y] vertices in normalized image coordinates ([0, 1]², y down), or [] for none"
                )
            }
            ParamType::Objects => "a list of object tables ({ labels = [...], volume = 0, tf = \"gray\", mode = \"shaded\", … })".into(),
            ParamType::Path => "a file path (string)".into(),
            ParamType::Str => "a string".into(),
        }
    }

    /// Checks a value's type (not its range); `Err` says what was expected.
    pub fn check(&self, v: &Value) -> Result<Typed, String> {
        let wrong = || format!("expected {}, found {}", self.describe(), v.type_name());
        let floats = |n: usize| -> Result<Typed, String> {
            match v.as_f64_list() {
                Some(list) if list.len() == n => Ok(Typed::Floats(list.iter().map(|x| *x as f32).collect())),
                Some(list) => Err(format!("expected {}, found a list of {}", self.describe(), list.len())),
                None => Err(wrong()),
            }
        };
        match self {
            ParamType::F32 => v.as_f64().map(|x| Typed::Floats(vec![x as f32])).ok_or_else(wrong),
            ParamType::I32 => match v {
                Value::Int(i) => i32::try_from(*i).map(Typed::I32).map_err(|_| format!("{i} does not fit in an i32")),
                _ => Err(wrong()),
            },
            ParamType::U32 => match v {
                Value::Int(i) => u32::try_from(*i).map(Typed::U32).map_err(|_| format!("{i} does not fit in a u32")),
                _ => Err(wrong()),
            },
            ParamType::Bool => match v {
                Value::Bool(b) => Ok(Typed::U32(*b as u32)),
                _ => Err(wrong()),
            },
            ParamType::Vec2 => floats(2),
            ParamType::Vec3 => floats(3),
            ParamType::Vec4 => floats(4),
            ParamType::Mat4 => {
                // Written row by row (as people write matrices), stored column-major.
                let Typed::Floats(rows) = floats(16)? else { unreachable!("floats() returns Floats") };
                let mut cols = vec![0.0f32; 16];
                for r in 0..4 {
                    for c in 0..4 {
                        cols[c * 4 + r] = rows[r * 4 + c];
                    }
                }
                Ok(Typed::Floats(cols))
            }
            ParamType::Enum(choices) => match v {
                Value::Str(s) => choices
                    .iter()
                    .position(|c| c == s)
                    .map(|i| Typed::U32(i as u32))
                    .ok_or_else(|| format!("`{s}` is not {}", self.describe())),
                _ => Err(wrong()),
            },
            ParamType::Tf => match v {
                Value::Str(s) => Ok(Typed::Tf(TfSource::Named(s.clone()))),
                _ => tf_points(v).map(|p| Typed::Tf(TfSource::Points(p))),
            },
            ParamType::Tf2d => crate::value::tf2d_boxes(v).map(Typed::Tf2d),
            ParamType::Polygon => crate::value::polygon(v, POLYGON_MAX).map(Typed::Polygon),
            ParamType::Objects => crate::value::objects::ObjectTable::parse(v).map(|t| Typed::Objects(Box::new(t))),
            ParamType::Path | ParamType::Str => match v {
                Value::Str(s) => Ok(Typed::Text(s.clone())),
                _ => Err(wrong()),
            },
        }
    }
}

impl ParamSpec {
    /// Checks type and range; the error says what is wrong with the value.
    pub fn check(&self, v: &Value) -> Result<Typed, (bool, String)> {
        let typed = self.ty.check(v).map_err(|e| (false, e))?;
        if let (Some((lo, hi)), Typed::Floats(xs)) = (self.range, &typed)
            && let Some(x) = xs.iter().find(|x| !(lo as f32..=hi as f32).contains(*x))
        {
            return Err((true, format!("{x} is outside the allowed range {lo} ..= {hi}")));
        }
        if let Some((lo, hi)) = self.range {
            let int = match &typed {
                Typed::I32(i) => Some(*i as f64),
                Typed::U32(u) if matches!(self.ty, ParamType::U32) => Some(*u as f64),
                _ => None,
            };
            if let Some(i) = int.filter(|i| !(lo..=hi).contains(i)) {
                return Err((true, format!("{i} is outside the allowed range {lo} ..= {hi}")));
            }
        }
        if let Typed::Floats(xs) = &typed
            && xs.iter().any(|x| !x.is_finite())
        {
            return Err((true, "the value is not a finite number".into()));
        }
        Ok(typed)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ResourceSpec {
    pub name: String,
    pub ty: ResourceType,
    /// The parameter the resource is built from (a `tf` for a `lut1d`).
    pub param: Option<String>,
    pub doc: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResourceType {
    /// One row of the transfer-function atlas; the body sees the row index
    /// as a `u32` field of its `Params` named after the resource.
    Lut1d,
    /// `LUT2D_ROWS` consecutive atlas rows (value across, gradient magnitude
    /// down), from a `tf2d` parameter; the body sees the first row.
    Lut2d,
    /// [`crate::value::objects::ROWS`] atlas rows from an `objects` parameter: the
    /// label → object table, then the objects' 1D and 2D tables.
    Objects,
}

impl ResourceType {
    /// Atlas rows the resource takes.
    pub fn rows(self) -> u32 {
        match self {
            ResourceType::Lut1d => 1,
            ResourceType::Lut2d => crate::value::tf::LUT2D_ROWS as u32,
            ResourceType::Objects => crate::value::objects::ROWS as u32,
        }
    }
}

//! Modality presets (`nodes/modalities/*.toml`) and colour maps
//! (`nodes/colormaps/*.toml`): data that says how a kind of image is usually
//! shown — its units, its default window, its default transfer function.
//!
//! ```toml
//! # nodes/modalities/ct.toml
//! name = "ct"
//! doc = "X-ray CT in Hounsfield units."
//! units = "HU"
//! hint = "ct"                  # files the loader recognises as CT pick this preset
//! window = [40.0, 400.0]       # default window: centre, width (in `units`)
//! tf = "ct-bone"               # a colour map name, or [[x, r, g, b, a], ...] over the window
//! [windows]                    # named windows the viewer and quick look offer
//! bone = [400.0, 1800.0]
//! ```

use crate::diag::Code;
use crate::diag::Diagnostic;
pub use crate::value::tf::{TfPoint, TfSource, eval_tf, rasterize};
use crate::value::{Value, tf_points};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq)]
pub struct Colormap {
    pub name: String,
    pub doc: String,
    pub points: Vec<TfPoint>,
    pub path: PathBuf,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Preset {
    pub name: String,
    pub doc: String,
    pub units: String,
    /// Which loader hint (`ct`, `mr`, `pet`, `label`) selects this preset, if any.
    pub hint: Option<String>,
    /// Default window: centre and width, in `units`.
    pub window: (f64, f64),
    pub windows: BTreeMap<String, (f64, f64)>,
    /// For data in arbitrary units: the default window spans these
    /// percentiles of the data instead of `window`.
    pub auto_window: Option<(f64, f64)>,
    pub tf: TfSource,
    pub path: PathBuf,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPreset {
    name: String,
    doc: String,
    units: String,
    hint: Option<String>,
    window: [f64; 2],
    #[serde(default)]
    windows: BTreeMap<String, [f64; 2]>,
    auto_window: Option<[f64; 2]>,
    tf: toml::Value,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawColormap {
    name: String,
    doc: String,
    points: toml::Value,
}

fn toml_error(path: &Path, what: &str, e: toml::de::Error) -> Diagnostic {
    Diagnostic::new(Code::NodeFileSchema, path, format!("invalid {what}: {}", e.message())).at(e.span(), "here")
}

fn tf_from(path: &Path, v: &toml::Value) -> Result<TfSource, Diagnostic> {
    let bad = |e: String| Diagnostic::new(Code::BadPresetTf, path, format!("invalid transfer function: {e}"));
    match Value::from_toml(v).map_err(bad)? {
        Value::Str(s) => Ok(TfSource::Named(s)),
        other => tf_points(&other).map(TfSource::Points).map_err(bad),
    }
}

fn check_window(path: &Path, name: &str, [c, w]: [f64; 2]) -> Result<(f64, f64), Diagnostic> {
    if c.is_finite() && w.is_finite() && w > 0.0 {
        Ok((c, w))
    } else {
        Err(Diagnostic::new(Code::BadPresetTf, path, format!("window `{name}` must be [centre, width] with a positive width")))
    }
}

pub fn parse_preset(path: &Path, text: &str) -> Result<Preset, Diagnostic> {
    let raw: RawPreset = toml::from_str(text).map_err(|e| toml_error(path, "modality preset", e))?;
    let mut windows = BTreeMap::new();
    for (name, w) in raw.windows {
        windows.insert(name.clone(), check_window(path, &name, w)?);
    }
    let auto_window = match raw.auto_window {
        Some([lo, hi]) if (0.0..=100.0).contains(&lo) && (0.0..=100.0).contains(&hi) && lo < hi => Some((lo, hi)),
        Some(_) => return Err(Diagnostic::new(Code::BadPresetTf, path, "auto_window must be two increasing percentiles in [0, 100]")),
        None => None,
    };
    Ok(Preset {
        auto_window,
        window: check_window(path, "window", raw.window)?,
        tf: tf_from(path, &raw.tf)?,
        name: raw.name,
        doc: raw.doc,
        units: raw.units,
        hint: raw.hint,
        windows,
        path: path.to_path_buf(),
    })
}

pub fn parse_colormap(path: &Path, text: &str) -> Result<Colormap, Diagnostic> {
    let raw: RawColormap = toml::from_str(text).map_err(|e| toml_error(path, "colour map", e))?;
    let points = match tf_from(path, &raw.points)? {
        TfSource::Points(p) => p,
        TfSource::Named(_) => {
            return Err(Diagnostic::new(Code::BadPresetTf, path, "a colour map's `points` must be a list of [x, r, g, b, a]"));
        }
    };
    Ok(Colormap { name: raw.name, doc: raw.doc, points, path: path.to_path_buf() })
}

//! NumPy arrays as volgraph [`Volume`]s, filled the way the NIfTI loader
//! fills them, so an array behaves like the same data saved as NIfTI.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use glam::{DMat4, DVec4};
use numpy::{Element, PyArrayDescrMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use volgraph::volume::{MAX_SAMPLES, ModalityHint, Volume, Voxels};

/// Numbers the in-memory volumes, so each gets a source of its own (the
/// renderer keys its textures by source).
static NEXT: AtomicU64 = AtomicU64::new(1);

/// What Python hands over for one volume: the array indexed `[i, j, k]`,
/// its 4×4 affine, the scaling and whether the image says it holds labels.
pub struct ArrayArgs<'py> {
    pub array: Bound<'py, PyAny>,
    pub affine: Bound<'py, PyAny>,
    pub slope: f64,
    pub intercept: f64,
    pub label_intent: bool,
}

fn bad(what: &str, message: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("volumes[{what}]: {message}"))
}

/// The volume for `args`; `what` names the key in error messages.
pub fn volume(py: Python<'_>, what: &str, args: &ArrayArgs<'_>) -> PyResult<Volume> {
    let arr = args.array.cast::<PyUntypedArray>().map_err(|_| bad(what, "the data is not a NumPy array"))?;
    if arr.ndim() != 3 {
        return Err(bad(
            what,
            format!("the array has {} dimension(s) (shape {:?}); a volume needs 3, indexed [i, j, k]", arr.ndim(), arr.shape()),
        ));
    }
    let shape = arr.shape();
    let dims = [shape[0], shape[1], shape[2]];
    if dims.contains(&0) {
        return Err(bad(what, format!("the array's shape {dims:?} has an empty axis")));
    }
    let count = dims.iter().try_fold(1u64, |n, &d| n.checked_mul(d as u64));
    if count.is_none_or(|n| n > MAX_SAMPLES) {
        return Err(bad(what, format!("the array's shape {dims:?} has more than {MAX_SAMPLES} voxels")));
    }
    let dtype = arr.dtype();
    let voxels = if dtype.is_equiv_to(&numpy::dtype::<u8>(py)) {
        Voxels::U8(i_fastest(&args.array)?)
    } else if dtype.is_equiv_to(&numpy::dtype::<i8>(py)) {
        Voxels::I8(i_fastest(&args.array)?)
    } else if dtype.is_equiv_to(&numpy::dtype::<u16>(py)) {
        Voxels::U16(i_fastest(&args.array)?)
    } else if dtype.is_equiv_to(&numpy::dtype::<i16>(py)) {
        Voxels::I16(i_fastest(&args.array)?)
    } else if dtype.is_equiv_to(&numpy::dtype::<u32>(py)) {
        Voxels::U32(i_fastest(&args.array)?)
    } else if dtype.is_equiv_to(&numpy::dtype::<i32>(py)) {
        Voxels::I32(i_fastest(&args.array)?)
    } else if dtype.is_equiv_to(&numpy::dtype::<f32>(py)) {
        Voxels::F32(i_fastest(&args.array)?)
    } else if dtype.is_equiv_to(&numpy::dtype::<f64>(py)) {
        Voxels::F64(i_fastest(&args.array)?)
    } else {
        return Err(bad(
            what,
            format!("unsupported dtype {dtype}; supported: uint8, int8, uint16, int16, uint32, int32, float32, float64"),
        ));
    };
    let affine = affine(what, &args.affine)?;
    let spacing = [0, 1, 2].map(|c| affine.col(c).truncate().length() as f32);
    // The NIfTI loader's rule: a zero or non-finite slope means no scaling;
    // a non-finite intercept with a valid slope is taken as 0.
    let (slope, intercept) = if args.slope == 0.0 || !args.slope.is_finite() {
        (1.0, 0.0)
    } else {
        (args.slope, if args.intercept.is_finite() { args.intercept } else { 0.0 })
    };
    let kind_hint = if args.label_intent { ModalityHint::Label } else { volgraph::volume::guess_hint(&voxels, slope, intercept) };
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    Ok(Volume {
        source: PathBuf::from(format!("<memory:{n}:{what}>")),
        dims,
        frames: 1,
        spacing,
        affine,
        voxels,
        slope,
        intercept,
        kind_hint,
        notices: Vec::new(),
        range_cache: Default::default(),
    })
}

/// The samples of a 3D array indexed `[i, j, k]`, `i` fastest (volgraph's
/// order, `index = i + ni*(j + nj*k)`), whatever the array's memory layout.
fn i_fastest<T: Element + Copy>(array: &Bound<'_, PyAny>) -> PyResult<Vec<T>> {
    let ro: PyReadonlyArray3<'_, T> = array.extract()?;
    // Reversed axes index [k, j, i]: their logical order runs i fastest.
    let view = ro.as_array().reversed_axes();
    Ok(match view.as_slice() {
        Some(s) => s.to_vec(),
        None => view.iter().copied().collect(),
    })
}

/// A 4×4 voxel → world matrix given as rows (NumPy / nibabel convention).
fn affine(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<DMat4> {
    let shape = obj.cast::<PyUntypedArray>().map(|a| a.shape().to_vec()).unwrap_or_default();
    if shape != [4, 4] {
        return Err(bad(what, format!("the affine must be a 4×4 array, not of shape {shape:?}")));
    }
    let ro: PyReadonlyArray2<'_, f64> = obj.extract().map_err(|_| bad(what, "the affine must hold float64 numbers"))?;
    let a = ro.as_array();
    if a.iter().any(|x| !x.is_finite()) {
        return Err(bad(what, "the affine has a non-finite entry"));
    }
    if [a[[3, 0]], a[[3, 1]], a[[3, 2]], a[[3, 3]]] != [0.0, 0.0, 0.0, 1.0] {
        return Err(bad(what, "the affine's last row must be [0, 0, 0, 1]"));
    }
    let m = DMat4::from_cols(
        DVec4::new(a[[0, 0]], a[[1, 0]], a[[2, 0]], 0.0),
        DVec4::new(a[[0, 1]], a[[1, 1]], a[[2, 1]], 0.0),
        DVec4::new(a[[0, 2]], a[[1, 2]], a[[2, 2]], 0.0),
        DVec4::new(a[[0, 3]], a[[1, 3]], a[[2, 3]], 1.0),
    );
    // What every loader accepts as an affine: finite, invertible.
    if !volgraph::volume::affine_ok(&m) {
        return Err(bad(what, "the affine is singular (its first three columns must span 3D space)"));
    }
    Ok(m)
}

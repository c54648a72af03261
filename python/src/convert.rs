//! numpy (or anything `numpy.asarray` takes) to nalgebra and slices, and
//! back. Shapes the signature fixes (a 3-vector, a 4 x 4 pose) are checked
//! here and raise `ValueError`; what the model checks (a configuration's
//! length, a non-unit rotation) raises the library's exceptions.

use std::borrow::Cow;

use nalgebra::{Isometry3, Matrix3, Matrix4, Vector3};
use numpy::ndarray::{Array2, ArrayView2};
use numpy::{
    AllowTypeChange, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2, PyArrayMethods,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::errors;

/// A 1-D float argument: a contiguous float64 array, read in place, or
/// anything else `numpy.asarray` takes (a list, an integer or strided
/// array), copied.
///
/// The array is read without rust-numpy's borrow tracking, which allocates
/// for every borrow (the tick path must not allocate). That is sound
/// because the module keeps the GIL (`gil_used`), the bindings run no
/// Python code while they read, and no Rust reference to the data
/// outlives the call.
pub(crate) enum Vector<'py> {
    Array(Bound<'py, PyArray1<f64>>),
    Owned(Vec<f64>),
}

impl<'a, 'py> FromPyObject<'a, 'py> for Vector<'py> {
    type Error = PyErr;

    fn extract(ob: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        if let Ok(a) = ob.cast::<PyArray1<f64>>() {
            if a.is_contiguous() {
                return Ok(Vector::Array(a.to_owned()));
            }
        }
        let like: PyArrayLike1<'py, f64, AllowTypeChange> = ob.extract()?;
        Ok(Vector::Owned(like.as_array().to_vec()))
    }
}

/// A 2-D float argument (as [`Vector`]).
pub(crate) enum Matrix<'py> {
    Array(Bound<'py, PyArray2<f64>>),
    Owned(Array2<f64>),
}

impl<'a, 'py> FromPyObject<'a, 'py> for Matrix<'py> {
    type Error = PyErr;

    fn extract(ob: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        if let Ok(a) = ob.cast::<PyArray2<f64>>() {
            return Ok(Matrix::Array(a.to_owned()));
        }
        let like: PyArrayLike2<'py, f64, AllowTypeChange> = ob.extract()?;
        Ok(Matrix::Owned(like.as_array().to_owned()))
    }
}

impl Matrix<'_> {
    fn view(&self) -> ArrayView2<'_, f64> {
        match self {
            // SAFETY: see `Vector`: the GIL is held, no Python code runs
            // while the view lives, and it does not outlive the call.
            Matrix::Array(a) => unsafe { a.as_array() },
            Matrix::Owned(a) => a.view(),
        }
    }
}

/// The argument's entries, in place when it is a contiguous float64 array.
pub(crate) fn slice<'a>(a: &'a Vector<'_>) -> Cow<'a, [f64]> {
    match a {
        // SAFETY: see `Vector`.
        Vector::Array(x) => match unsafe { x.as_slice() } {
            Ok(s) => Cow::Borrowed(s),
            // Contiguity was checked at extraction.
            Err(_) => Cow::Owned(x.to_vec().unwrap_or_default()),
        },
        Vector::Owned(v) => Cow::Borrowed(v),
    }
}

/// A new float array of `n` entries written by `f` (no borrow tracking:
/// nobody else holds the new array).
pub(crate) fn new_vector<'py>(
    py: Python<'py>,
    n: usize,
    f: impl FnOnce(&mut [f64]) -> PyResult<()>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let out = PyArray1::<f64>::zeros(py, n, false);
    write_out(&out, f)?;
    Ok(out)
}

/// `out` as a float64 array, or a `ValueError` that says what it must be.
pub(crate) fn out_array<'py>(out: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
    out.cast::<PyArray1<f64>>()
        .cloned()
        .map_err(|_| PyValueError::new_err("out must be a 1-D numpy array of float64"))
}

/// Whether `v` is an array sharing its data with `out` (writing `out`
/// while reading `v` would alias).
pub(crate) fn aliases(v: &Vector<'_>, out: &Bound<'_, PyArray1<f64>>) -> bool {
    match v {
        Vector::Array(a) => a.data() == out.data(),
        Vector::Owned(_) => false,
    }
}

/// Runs `f` on the entries of an output array (no borrow tracking, as
/// [`Vector`]): it must be contiguous and writeable.
pub(crate) fn write_out<R>(
    out: &Bound<'_, PyArray1<f64>>,
    f: impl FnOnce(&mut [f64]) -> PyResult<R>,
) -> PyResult<R> {
    // SAFETY: reading the flags of a live array object.
    let writeable =
        unsafe { (*out.as_array_ptr()).flags } & numpy::npyffi::NPY_ARRAY_WRITEABLE != 0;
    if !writeable {
        return Err(PyValueError::new_err("out must be a writeable array"));
    }
    // SAFETY: see `Vector`; the bindings never hold another reference to
    // an output array's data while they write it, and the slice does not
    // outlive `f`.
    let slice = unsafe { out.as_slice_mut() }
        .map_err(|_| PyValueError::new_err("out must be a contiguous float64 array"))?;
    f(slice)
}

pub(crate) fn vector3(a: &Vector<'_>, name: &str) -> PyResult<Vector3<f64>> {
    let v = slice(a);
    if v.len() != 3 {
        return Err(PyValueError::new_err(format!(
            "{name} must have 3 entries, not {}",
            v.len()
        )));
    }
    Ok(Vector3::new(v[0], v[1], v[2]))
}

pub(crate) fn pixel(a: &Vector<'_>, name: &str) -> PyResult<[f64; 2]> {
    let v = slice(a);
    if v.len() != 2 {
        return Err(PyValueError::new_err(format!(
            "{name} must have 2 entries [px], not {}",
            v.len()
        )));
    }
    Ok([v[0], v[1]])
}

fn fixed<const R: usize, const C: usize>(a: &Matrix<'_>, name: &str) -> PyResult<[[f64; C]; R]> {
    let m = a.view();
    if m.shape() != [R, C] {
        return Err(PyValueError::new_err(format!(
            "{name} must be a {R} x {C} array, not {:?}",
            m.shape()
        )));
    }
    let mut out = [[0.0; C]; R];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = m[(i, j)];
        }
    }
    Ok(out)
}

/// A 4 x 4 homogeneous transform `[R p; 0 0 0 1]` (`base_from_frame`, \[m\]).
pub(crate) fn pose(a: &Matrix<'_>, name: &str) -> PyResult<Isometry3<f64>> {
    let m = fixed::<4, 4>(a, name)?;
    let m = Matrix4::from_fn(|i, j| m[i][j]);
    hqp::tasks::pose_from_matrix(&m).map_err(errors::task)
}

/// A 3 x 3 rotation matrix.
pub(crate) fn rotation(a: &Matrix<'_>, name: &str) -> PyResult<nalgebra::UnitQuaternion<f64>> {
    let m = fixed::<3, 3>(a, name)?;
    let m = Matrix3::from_fn(|i, j| m[i][j]);
    hqp::tasks::rotation_from_matrix(&m).map_err(errors::task)
}

pub(crate) fn pose_to_py<'py>(py: Python<'py>, pose: &Isometry3<f64>) -> Bound<'py, PyArray2<f64>> {
    let m = pose.to_homogeneous();
    matrix_to_py(py, 4, 4, |i, j| m[(i, j)])
}

pub(crate) fn rotation_to_py<'py>(
    py: Python<'py>,
    r: &nalgebra::UnitQuaternion<f64>,
) -> Bound<'py, PyArray2<f64>> {
    let m = r.to_rotation_matrix().into_inner();
    matrix_to_py(py, 3, 3, |i, j| m[(i, j)])
}

pub(crate) fn vector3_to_py<'py>(py: Python<'py>, v: &Vector3<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v.as_slice())
}

/// A new `rows x cols` float array with entry `(i, j) = f(i, j)`.
pub(crate) fn matrix_to_py<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    f: impl Fn(usize, usize) -> f64,
) -> Bound<'py, PyArray2<f64>> {
    let a = numpy::ndarray::Array2::from_shape_fn((rows, cols), |(i, j)| f(i, j));
    PyArray2::from_owned_array(py, a)
}

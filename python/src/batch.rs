//! `reach_batch`: many reach problems on one model, across all cores, with
//! the GIL released.

use hqp::batch::{ReachProblem, ReachSettings, reach_batch};
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike2, PyArrayLike3, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors;
use crate::model::PyModel;

/// Solves `len(targets)` problems: `frame` of `model` from `starts[i]`
/// (`N x nq`) to `targets[i]` (`N x 4 x 4`, base frame), each to
/// convergence (`position_tolerance` [m], `orientation_tolerance` [rad]) or
/// `max_iterations`. `threads`: worker threads (default one per core).
/// The GIL is released while it runs. Returns a dict of arrays: `q`
/// (`N x nq`), `converged` (`N`, bool), `iterations`, `position_error`
/// [m], `orientation_error` [rad].
#[pyfunction]
#[pyo3(name = "reach_batch", signature = (model, frame, starts, targets, *, position_tolerance = 1e-5, orientation_tolerance = 1e-4, max_iterations = 50, threads = None))]
#[allow(clippy::too_many_arguments)]
fn py_reach_batch<'py>(
    py: Python<'py>,
    model: &PyModel,
    frame: &Bound<'py, PyAny>,
    starts: PyArrayLike2<'py, f64, AllowTypeChange>,
    targets: PyArrayLike3<'py, f64, AllowTypeChange>,
    position_tolerance: f64,
    orientation_tolerance: f64,
    max_iterations: usize,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    let frame = model.frame_of(frame)?;
    let s = starts.as_array();
    let t = targets.as_array();
    let n = s.shape()[0];
    if t.shape() != [n, 4, 4] {
        return Err(PyValueError::new_err(format!(
            "targets must be {n} x 4 x 4 (one pose per start), not {:?}",
            t.shape()
        )));
    }
    let mut problems = Vec::with_capacity(n);
    for i in 0..n {
        let m = nalgebra::Matrix4::from_fn(|r, c| t[(i, r, c)]);
        let pose = hqp::tasks::pose_from_matrix(&m)
            .map_err(|e| errors::BatchError::new_err(format!("target {i}: {e}")))?;
        problems.push(ReachProblem::new(s.row(i).to_vec(), pose));
    }
    let mut settings = ReachSettings::new(frame);
    settings.position_tolerance = position_tolerance;
    settings.orientation_tolerance = orientation_tolerance;
    settings.max_iterations = max_iterations;
    settings.threads = threads;
    let m = model.0.clone();
    let results = py
        .detach(move || reach_batch(&m, &problems, &settings))
        .map_err(errors::batch)?;
    let nq = model.0.nq();
    let q = PyArray2::<f64>::zeros(py, [n, nq], false);
    {
        let mut w = q.readwrite();
        let mut a = w.as_array_mut();
        for (i, r) in results.iter().enumerate() {
            for (j, x) in r.q.iter().enumerate() {
                a[(i, j)] = *x;
            }
        }
    }
    let d = PyDict::new(py);
    d.set_item("q", q)?;
    d.set_item(
        "converged",
        PyArray1::from_iter(py, results.iter().map(|r| r.converged)),
    )?;
    d.set_item(
        "iterations",
        PyArray1::from_iter(py, results.iter().map(|r| r.iterations as u64)),
    )?;
    d.set_item(
        "position_error",
        PyArray1::from_iter(py, results.iter().map(|r| r.position_error)),
    )?;
    d.set_item(
        "orientation_error",
        PyArray1::from_iter(py, results.iter().map(|r| r.orientation_error)),
    )?;
    Ok(d)
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(py_reach_batch, m)?)
}

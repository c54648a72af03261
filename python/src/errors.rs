//! Rust errors as Python exceptions. Every exception derives from
//! `hqp.HqpError` and carries the Rust error's message; an honest solver
//! failure is a status, never an exception.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    hqp,
    HqpError,
    PyException,
    "Base of every exception hqp raises (misuse or bad input; never an honest solver failure)."
);
create_exception!(
    hqp,
    ModelError,
    HqpError,
    "A URDF that cannot be loaded, a configuration of the wrong length or outside the model, an unknown frame."
);
create_exception!(
    hqp,
    TaskError,
    HqpError,
    "A task or constraint parameter out of range (a NaN target, a negative gain)."
);
create_exception!(
    hqp,
    GeometryError,
    HqpError,
    "A shape that cannot be built (a negative radius, a zero-length capsule, an unreadable mesh)."
);
create_exception!(
    hqp,
    SolveError,
    HqpError,
    "Misuse of the solver: a state of another model, a qdot of the wrong length, an empty level, a task used twice."
);
create_exception!(
    hqp,
    BatchError,
    HqpError,
    "A batch that cannot run: settings out of range or a malformed problem."
);

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("HqpError", py.get_type::<HqpError>())?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    m.add("TaskError", py.get_type::<TaskError>())?;
    m.add("GeometryError", py.get_type::<GeometryError>())?;
    m.add("SolveError", py.get_type::<SolveError>())?;
    m.add("BatchError", py.get_type::<BatchError>())?;
    Ok(())
}

/// `err` as the exception of its kind, with its message (and the messages
/// of its sources).
pub(crate) fn model(err: hqp::model::ModelError) -> PyErr {
    ModelError::new_err(message(&err))
}

pub(crate) fn task(err: hqp::tasks::TaskError) -> PyErr {
    TaskError::new_err(message(&err))
}

pub(crate) fn geometry(err: hqp::geometry::GeometryError) -> PyErr {
    GeometryError::new_err(message(&err))
}

pub(crate) fn solve(err: hqp::solver::SolveError) -> PyErr {
    SolveError::new_err(message(&err))
}

pub(crate) fn batch(err: hqp::batch::BatchError) -> PyErr {
    BatchError::new_err(message(&err))
}

/// A misuse the bindings catch themselves (a task added twice, a dead
/// lock).
pub(crate) fn misuse(what: impl Into<String>) -> PyErr {
    SolveError::new_err(what.into())
}

/// The error's message followed by its sources' (`a: b: c`).
pub(crate) fn message(err: &dyn std::error::Error) -> String {
    let mut text = err.to_string();
    let mut source = err.source();
    while let Some(s) = source {
        let next = s.to_string();
        if !text.contains(&next) {
            text.push_str(": ");
            text.push_str(&next);
        }
        source = s.source();
    }
    text
}

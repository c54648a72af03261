//! Python bindings of `hqp` (imported as `hqp`; this is its native part,
//! `hqp._hqp`). Each Python class wraps one Rust type and keeps its
//! documentation's units and frames; `hqp/__init__.pyi` is the typed API.
//!
//! Layout, along the data flow: `errors` (Rust errors to Python
//! exceptions), `convert` (numpy and nested lists to nalgebra and back),
//! `model` (model, state, frames), `shapes`, `tasks`, `constraints`,
//! `solver` (settings, builder, hierarchy, per-level reports), `batch`
//! (many reach problems with the GIL released) and `alloc` (the counting
//! allocator the tests use to prove the tick path allocates nothing).

mod alloc;
mod batch;
mod cell;
mod constraints;
mod convert;
mod errors;
mod model;
mod shapes;
mod solver;
mod tasks;

use pyo3::prelude::*;

/// The native module `hqp._hqp`; `import hqp` re-exports all of it.
// `gil_used`: the array arguments are read in place under the GIL (see
// `convert::Vector`).
#[pymodule(gil_used = true)]
fn _hqp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    model::register(m)?;
    shapes::register(m)?;
    tasks::register(m)?;
    constraints::register(m)?;
    solver::register(m)?;
    batch::register(m)?;
    alloc::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

//! Where a Python task or constraint keeps its Rust value: in the object
//! until a builder builds it into a hierarchy, then in the hierarchy (the
//! object keeps the handle). Setters work the same in both states, as in
//! pink: `task.set_target(...)` before or after `build`.

use std::marker::PhantomData;
use std::sync::{Mutex, MutexGuard};

use hqp::constraints::Constraint;
use hqp::solver::{ConstraintHandle, Hqp, HqpBuilder, SolveError, TaskHandle};
use hqp::tasks::{Task, TaskError};
use pyo3::PyClass;
use pyo3::prelude::*;

use crate::errors;
use crate::solver::PyHqp;

/// Locks `m`; a lock poisoned by a panic is reported, not propagated.
pub(crate) fn lock<T>(m: &Mutex<T>) -> PyResult<MutexGuard<'_, T>> {
    m.lock()
        .map_err(|_| errors::misuse("an earlier call panicked while it held this object"))
}

/// Tasks or constraints: how a value enters a builder and is found again
/// in the hierarchy.
pub(crate) trait Kind<T>: Send + Sync + 'static {
    /// The typed handle the builder returns.
    type Handle: Copy + Send + Sync + 'static;
    /// What the kind is called in messages.
    const NAME: &'static str;
    fn add(builder: &mut HqpBuilder, level: usize, item: T) -> Self::Handle;
    fn get(hqp: &Hqp, h: Self::Handle) -> Result<&T, SolveError>;
    fn get_mut(hqp: &mut Hqp, h: Self::Handle) -> Result<&mut T, SolveError>;
    fn set_enabled(hqp: &mut Hqp, h: Self::Handle, on: bool) -> Result<(), SolveError>;
    fn enabled(hqp: &Hqp, h: Self::Handle) -> Result<bool, SolveError>;
    fn level(h: Self::Handle) -> usize;
}

/// Tasks.
pub(crate) struct Tasks;
/// Constraints.
pub(crate) struct Constraints;

impl<T: Task + Clone> Kind<T> for Tasks {
    type Handle = TaskHandle<T>;
    const NAME: &'static str = "task";
    fn add(builder: &mut HqpBuilder, level: usize, item: T) -> Self::Handle {
        builder.task(level, item)
    }
    fn get(hqp: &Hqp, h: Self::Handle) -> Result<&T, SolveError> {
        hqp.task(h)
    }
    fn get_mut(hqp: &mut Hqp, h: Self::Handle) -> Result<&mut T, SolveError> {
        hqp.task_mut(h)
    }
    fn set_enabled(hqp: &mut Hqp, h: Self::Handle, on: bool) -> Result<(), SolveError> {
        hqp.set_task_enabled(h, on)
    }
    fn enabled(hqp: &Hqp, h: Self::Handle) -> Result<bool, SolveError> {
        hqp.task_enabled(h)
    }
    fn level(h: Self::Handle) -> usize {
        h.level()
    }
}

impl<C: Constraint + Clone> Kind<C> for Constraints {
    type Handle = ConstraintHandle<C>;
    const NAME: &'static str = "constraint";
    fn add(builder: &mut HqpBuilder, level: usize, item: C) -> Self::Handle {
        builder.constraint(level, item)
    }
    fn get(hqp: &Hqp, h: Self::Handle) -> Result<&C, SolveError> {
        hqp.constraint(h)
    }
    fn get_mut(hqp: &mut Hqp, h: Self::Handle) -> Result<&mut C, SolveError> {
        hqp.constraint_mut(h)
    }
    fn set_enabled(hqp: &mut Hqp, h: Self::Handle, on: bool) -> Result<(), SolveError> {
        hqp.set_constraint_enabled(h, on)
    }
    fn enabled(hqp: &Hqp, h: Self::Handle) -> Result<bool, SolveError> {
        hqp.constraint_enabled(h)
    }
    fn level(h: Self::Handle) -> usize {
        h.level()
    }
}

enum Slot<T, H> {
    /// Not built yet: the value, and whether it starts enabled.
    Free { item: T, enabled: bool },
    /// Built into `hqp`, which holds the value.
    Built { hqp: Py<PyHqp>, handle: H },
}

/// The Rust value behind a Python task or constraint.
pub(crate) struct Cell<T, K: Kind<T>> {
    slot: Mutex<Slot<T, K::Handle>>,
    kind: PhantomData<K>,
}

/// A built value's setter: puts the object in the `Built` state.
pub(crate) type Binder = Box<dyn FnOnce(Python<'_>, &Py<PyHqp>) -> PyResult<()>>;

impl<T: Clone + Send + 'static, K: Kind<T>> Cell<T, K> {
    pub(crate) fn new(item: T) -> Self {
        Self {
            slot: Mutex::new(Slot::Free {
                item,
                enabled: true,
            }),
            kind: PhantomData,
        }
    }

    /// Runs `f` on the value.
    pub(crate) fn read<R>(&self, py: Python<'_>, f: impl FnOnce(&T) -> R) -> PyResult<R> {
        match &*lock(&self.slot)? {
            Slot::Free { item, .. } => Ok(f(item)),
            Slot::Built { hqp, handle } => {
                let hqp = lock(&hqp.bind(py).get().inner)?;
                K::get(&hqp, *handle).map(f).map_err(errors::solve)
            }
        }
    }

    /// Runs the setter `f` on the value.
    pub(crate) fn write<R>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut T) -> Result<R, TaskError>,
    ) -> PyResult<R> {
        match &mut *lock(&self.slot)? {
            Slot::Free { item, .. } => f(item).map_err(errors::task),
            Slot::Built { hqp, handle } => {
                let mut hqp = lock(&hqp.bind(py).get().inner)?;
                let item = K::get_mut(&mut hqp, *handle).map_err(errors::solve)?;
                f(item).map_err(errors::task)
            }
        }
    }

    /// Runs `f` with the hierarchy and the handle; a value not built yet
    /// is a `SolveError` naming `what`.
    pub(crate) fn with_solver<R>(
        &self,
        py: Python<'_>,
        what: &str,
        f: impl FnOnce(&Hqp, K::Handle) -> Result<R, SolveError>,
    ) -> PyResult<R> {
        match &*lock(&self.slot)? {
            Slot::Free { .. } => Err(errors::misuse(format!(
                "{what}: the {} is not in a built hierarchy yet",
                K::NAME
            ))),
            Slot::Built { hqp, handle } => {
                let hqp = lock(&hqp.bind(py).get().inner)?;
                f(&hqp, *handle).map_err(errors::solve)
            }
        }
    }

    pub(crate) fn enabled(&self, py: Python<'_>) -> PyResult<bool> {
        match &*lock(&self.slot)? {
            Slot::Free { enabled, .. } => Ok(*enabled),
            Slot::Built { hqp, handle } => {
                let hqp = lock(&hqp.bind(py).get().inner)?;
                K::enabled(&hqp, *handle).map_err(errors::solve)
            }
        }
    }

    /// Switches the value on or off; in a hierarchy this allocates nothing
    /// and takes effect at the next solve.
    pub(crate) fn set_enabled(&self, py: Python<'_>, on: bool) -> PyResult<()> {
        match &mut *lock(&self.slot)? {
            Slot::Free { enabled, .. } => {
                *enabled = on;
                Ok(())
            }
            Slot::Built { hqp, handle } => {
                let mut hqp = lock(&hqp.bind(py).get().inner)?;
                K::set_enabled(&mut hqp, *handle, on).map_err(errors::solve)
            }
        }
    }

    /// The level (0-based) of a built value.
    pub(crate) fn level(&self) -> PyResult<Option<usize>> {
        Ok(match &*lock(&self.slot)? {
            Slot::Free { .. } => None,
            Slot::Built { handle, .. } => Some(K::level(*handle)),
        })
    }
}

/// A frozen Python class that holds a [`Cell`].
pub(crate) trait HasCell<T, K: Kind<T>>:
    PyClass<Frozen = pyo3::pyclass::boolean_struct::True> + Sync
{
    fn cell(&self) -> &Cell<T, K>;
}

/// Adds a copy of `obj`'s value to `builder` at `level`, and returns what
/// binds `obj` to the hierarchy once it is built. A value that is already
/// in a hierarchy is refused.
pub(crate) fn add_to<T, K, C>(
    obj: Py<C>,
    builder: &mut HqpBuilder,
    level: usize,
) -> PyResult<Binder>
where
    T: Clone + Send + 'static,
    K: Kind<T>,
    C: HasCell<T, K>,
{
    let (item, enabled) = match &*lock(&obj.get().cell().slot)? {
        Slot::Free { item, enabled } => (item.clone(), *enabled),
        Slot::Built { .. } => {
            return Err(errors::misuse(format!(
                "this {} is already part of a built hierarchy; make a new one",
                K::NAME
            )));
        }
    };
    let handle = K::add(builder, level, item);
    Ok(Box::new(move |py: Python<'_>, hqp: &Py<PyHqp>| {
        let cell = obj.get().cell();
        *lock(&cell.slot)? = Slot::Built {
            hqp: hqp.clone_ref(py),
            handle,
        };
        if !enabled {
            cell.set_enabled(py, false)?;
        }
        Ok(())
    }))
}

/// The list of a kind's Python classes, for the builder: `add(obj,
/// builder, level)` adds a copy of `obj`'s value and returns its binder
/// (`None` when `obj` is none of the classes), `$is(obj)` says whether it is
/// one of them, `register` adds the classes to the module.
macro_rules! class_list {
    ($kind:ty, $is:ident, $($py:ident: $rust:ty),* $(,)?) => {
        pub(crate) fn add(
            obj: &Bound<'_, PyAny>,
            builder: &mut HqpBuilder,
            level: usize,
        ) -> PyResult<Option<$crate::cell::Binder>> {
            $(
                if let Ok(x) = obj.cast::<$py>() {
                    return $crate::cell::add_to::<$rust, $kind, $py>(x.clone().unbind(), builder, level)
                        .map(Some);
                }
            )*
            Ok(None)
        }

        pub(crate) fn $is(obj: &Bound<'_, PyAny>) -> bool {
            false $(|| obj.cast::<$py>().is_ok())*
        }

        pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
            $(m.add_class::<$py>()?;)*
            Ok(())
        }
    };
}
pub(crate) use class_list;

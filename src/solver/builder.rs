//! Collecting the levels of a hierarchy, and the typed handles that give
//! its tasks and constraints back.

use std::marker::PhantomData;

use super::{Hqp, HqpSettings, SolveError};
use crate::constraints::Constraint;
use crate::tasks::Task;

/// Typed handle of a task owned by an [`Hqp`]: [`Hqp::task_mut`] returns
/// `&mut T` for retargeting between ticks.
#[derive(Debug)]
pub struct TaskHandle<T> {
    pub(super) level: usize,
    pub(super) index: usize,
    _type: PhantomData<fn() -> T>,
}

impl<T> Clone for TaskHandle<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for TaskHandle<T> {}

impl<T> TaskHandle<T> {
    /// Level of the task (0 = highest priority).
    pub fn level(&self) -> usize {
        self.level
    }

    /// Index of the task in its level (the index a
    /// [`LevelFailure`](super::LevelFailure) reports).
    pub fn index(&self) -> usize {
        self.index
    }
}

/// Typed handle of a constraint owned by an [`Hqp`].
#[derive(Debug)]
pub struct ConstraintHandle<C> {
    pub(super) level: usize,
    pub(super) index: usize,
    _type: PhantomData<fn() -> C>,
}

impl<C> Clone for ConstraintHandle<C> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<C> Copy for ConstraintHandle<C> {}

impl<C> ConstraintHandle<C> {
    /// Level that introduces the constraint (0 = highest priority).
    pub fn level(&self) -> usize {
        self.level
    }

    /// Index of the constraint in its level.
    pub fn index(&self) -> usize {
        self.index
    }
}

/// The tasks and constraints added at one level.
#[derive(Debug, Default)]
pub(super) struct LevelSpec {
    pub(super) tasks: Vec<Box<dyn Task>>,
    pub(super) constraints: Vec<Box<dyn Constraint>>,
}

/// Collects the levels, tasks and constraints of a hierarchy; [`build`]
/// validates the settings and sizes every buffer.
///
/// [`build`]: HqpBuilder::build
#[derive(Debug)]
pub struct HqpBuilder {
    dof: usize,
    levels: Vec<LevelSpec>,
}

impl HqpBuilder {
    /// A hierarchy for a robot with `dof` joints.
    pub fn new(dof: usize) -> Self {
        Self {
            dof,
            levels: Vec::new(),
        }
    }

    fn level_mut(&mut self, level: usize) -> &mut LevelSpec {
        if self.levels.len() <= level {
            self.levels.resize_with(level + 1, LevelSpec::default);
        }
        &mut self.levels[level]
    }

    /// Adds a task at `level` (0 = highest priority; levels are created as
    /// needed). A task with zero rows is allowed and does nothing.
    pub fn task<T: Task>(&mut self, level: usize, task: T) -> TaskHandle<T> {
        let tasks = &mut self.level_mut(level).tasks;
        tasks.push(Box::new(task));
        TaskHandle {
            level,
            index: tasks.len() - 1,
            _type: PhantomData,
        }
    }

    /// Adds a constraint that holds from `level` down to the lowest level.
    /// A constraint with zero rows is allowed and does nothing.
    pub fn constraint<C: Constraint>(
        &mut self,
        level: usize,
        constraint: C,
    ) -> ConstraintHandle<C> {
        let constraints = &mut self.level_mut(level).constraints;
        constraints.push(Box::new(constraint));
        ConstraintHandle {
            level,
            index: constraints.len() - 1,
            _type: PhantomData,
        }
    }

    /// Validates the settings (the backend's included), sizes the workspace
    /// and prepares the QP backend. Everything the per-tick
    /// [`Hqp::solve`] needs is allocated here.
    ///
    /// # Errors
    /// [`SolveError::InvalidSettings`] naming the field,
    /// [`SolveError::EmptyHierarchy`].
    pub fn build(self, settings: HqpSettings) -> Result<Hqp, SolveError> {
        settings.validate()?;
        if self.levels.is_empty() {
            return Err(SolveError::EmptyHierarchy);
        }
        Hqp::new(self.dof, self.levels, settings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::JointAccelerationLimit;
    use crate::tasks::PostureTask;

    #[test]
    fn handles_count_within_their_level() {
        let mut b = HqpBuilder::new(2);
        let a = b.task(1, PostureTask::new(&[0.0; 2]).unwrap());
        let c = b.task(1, PostureTask::new(&[0.0; 2]).unwrap());
        let d = b.task(0, PostureTask::new(&[0.0; 2]).unwrap());
        let e = b.constraint(1, JointAccelerationLimit::new(&[1.0; 2]).unwrap());
        assert_eq!((a.level(), a.index()), (1, 0));
        assert_eq!((c.level(), c.index()), (1, 1));
        assert_eq!((d.level(), d.index()), (0, 0));
        assert_eq!((e.level(), e.index()), (1, 0));
        assert_eq!(b.levels.len(), 2);
    }

    #[test]
    fn an_empty_hierarchy_is_refused() {
        assert!(matches!(
            HqpBuilder::new(3).build(HqpSettings::default()),
            Err(SolveError::EmptyHierarchy)
        ));
    }
}

//! Collecting the levels of a hierarchy, and the typed handles that give
//! its tasks and constraints back.

use std::marker::PhantomData;

use super::hqp::Prediction;
use super::info::ItemKind;
use super::{Hqp, HqpSettings, SolveError};
use crate::constraints::Constraint;
use crate::model::{FrameId, Model, next_tag};
use crate::tasks::Task;

/// Typed handle of a task owned by an [`Hqp`]: [`Hqp::task_mut`] returns
/// `&mut T` for retargeting between ticks, [`Hqp::task_error`] its error
/// after a solve.
#[derive(Debug)]
pub struct TaskHandle<T> {
    pub(super) level: usize,
    pub(super) index: usize,
    pub(super) owner: u64,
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
    pub(super) owner: u64,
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
/// checks every task and constraint against the model, validates the
/// settings and sizes every buffer.
///
/// [`build`]: HqpBuilder::build
#[derive(Debug)]
pub struct HqpBuilder {
    model: Model,
    levels: Vec<LevelSpec>,
    owner: u64,
    /// The first item added at a level past [`Self::MAX_LEVELS`], reported
    /// by [`Self::build`].
    out_of_range: Option<SolveError>,
}

impl HqpBuilder {
    /// A hierarchy for `model`: its velocity vector (`nv` entries) is what
    /// the hierarchy solves for, and [`Hqp::solve`] takes a
    /// [`KinematicState`](crate::model::KinematicState) of this model.
    pub fn new(model: &Model) -> Self {
        Self {
            model: model.clone(),
            levels: Vec::new(),
            owner: next_tag(),
            out_of_range: None,
        }
    }

    /// How many levels a hierarchy may have: level indices run from 0 to
    /// `MAX_LEVELS - 1`. (A level costs memory and a QP per tick; whole-body
    /// stacks use about ten.)
    pub const MAX_LEVELS: usize = 256;

    /// The level `level`, created (with the empty ones before it) as needed;
    /// `None` past [`Self::MAX_LEVELS`], remembered for [`Self::build`].
    fn level_mut(&mut self, level: usize, item: ItemKind) -> Option<&mut LevelSpec> {
        if level >= Self::MAX_LEVELS {
            self.out_of_range
                .get_or_insert(SolveError::LevelOutOfRange {
                    level,
                    item,
                    max: Self::MAX_LEVELS - 1,
                });
            return None;
        }
        if self.levels.len() <= level {
            self.levels.resize_with(level + 1, LevelSpec::default);
        }
        Some(&mut self.levels[level])
    }

    /// Adds a task at `level` (0 = highest priority; levels are created as
    /// needed, up to [`Self::MAX_LEVELS`]; every level below the lowest
    /// one used must hold something, or [`Self::build`] returns
    /// [`SolveError::EmptyLevel`]). A task with zero rows is allowed
    /// and does nothing. A level past the maximum is not an error here (the
    /// handle returned then names no task) but makes [`Self::build`] return
    /// [`SolveError::LevelOutOfRange`].
    pub fn task<T: Task>(&mut self, level: usize, task: T) -> TaskHandle<T> {
        let owner = self.owner;
        let index = match self.level_mut(level, ItemKind::Task) {
            Some(spec) => {
                spec.tasks.push(Box::new(task));
                spec.tasks.len() - 1
            }
            None => usize::MAX,
        };
        TaskHandle {
            level,
            index,
            owner,
            _type: PhantomData,
        }
    }

    /// Adds a constraint that holds from `level` down to the lowest level.
    /// A constraint with zero rows is allowed and does nothing. A level past
    /// [`Self::MAX_LEVELS`] makes [`Self::build`] return
    /// [`SolveError::LevelOutOfRange`], as for [`Self::task`].
    pub fn constraint<C: Constraint>(
        &mut self,
        level: usize,
        constraint: C,
    ) -> ConstraintHandle<C> {
        let owner = self.owner;
        let index = match self.level_mut(level, ItemKind::Constraint) {
            Some(spec) => {
                spec.constraints.push(Box::new(constraint));
                spec.constraints.len() - 1
            }
            None => usize::MAX,
        };
        ConstraintHandle {
            level,
            index,
            owner,
            _type: PhantomData,
        }
    }

    /// Checks every task and constraint against the model
    /// ([`Task::prepare`], [`Constraint::prepare`]: frame ids of this model,
    /// vectors of its lengths), validates the settings (the backend's
    /// included), sizes the workspace and prepares the QP backend.
    /// Everything the per-tick [`Hqp::solve`] needs is allocated here.
    ///
    /// # Errors
    /// [`SolveError::InvalidItem`] naming the level and item,
    /// [`SolveError::InvalidSettings`] naming the field,
    /// [`SolveError::EmptyHierarchy`], [`SolveError::EmptyLevel`],
    /// [`SolveError::LevelOutOfRange`].
    pub fn build(mut self, settings: HqpSettings) -> Result<Hqp, SolveError> {
        if let Some(error) = self.out_of_range.take() {
            return Err(error);
        }
        settings.validate()?;
        if self.levels.is_empty() {
            return Err(SolveError::EmptyHierarchy);
        }
        if let Some(level) = self
            .levels
            .iter()
            .position(|l| l.tasks.is_empty() && l.constraints.is_empty())
        {
            return Err(SolveError::EmptyLevel { level });
        }
        for (level, spec) in self.levels.iter_mut().enumerate() {
            for (index, task) in spec.tasks.iter_mut().enumerate() {
                task.prepare(&self.model)
                    .map_err(|cause| SolveError::InvalidItem {
                        level,
                        item: ItemKind::Task,
                        index,
                        cause,
                    })?;
            }
            for (index, c) in spec.constraints.iter_mut().enumerate() {
                c.prepare(&self.model)
                    .map_err(|cause| SolveError::InvalidItem {
                        level,
                        item: ItemKind::Constraint,
                        index,
                        cause,
                    })?;
            }
        }
        let base: FrameId = self.model.base();
        let predict = self
            .levels
            .iter()
            .any(|l| l.tasks.iter().any(|t| t.needs_prediction()));
        let prediction = predict.then(|| Prediction::new(&self.model));
        Hqp::new(
            self.model.nv(),
            base,
            self.owner,
            self.levels,
            settings,
            prediction,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::JointAccelerationLimit;
    use crate::tasks::PostureTask;

    fn two_joints() -> Model {
        let urdf = r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
            <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
              <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1"/></joint>
            <joint name="j2" type="revolute"><parent link="b"/><child link="c"/>
              <axis xyz="0 1 0"/><limit lower="-1" upper="1" velocity="1"/></joint>
            </robot>"#;
        Model::from_urdf_str(urdf).unwrap()
    }

    #[test]
    fn handles_count_within_their_level() {
        let mut b = HqpBuilder::new(&two_joints());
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
            HqpBuilder::new(&two_joints()).build(HqpSettings::default()),
            Err(SolveError::EmptyHierarchy)
        ));
    }
}

use faer::MatMut;

use super::{Task, TaskError, TaskGains, gains_setters};
use crate::geometry::{Separation, Shape, ShapePair};
use crate::model::{KinematicState, Model};

/// Holds two shapes at a given distance (the equality form of
/// [`DistanceConstraint`](crate::constraints::DistanceConstraint)).
///
/// * e(q) = d(q) - d_target  (1 row) \[m\]
/// * J(q) = J_d = n^T (J_A(p_A) - J_B(p_B))  (1 x dof)
///
/// with the distance, normal and witness points of [`ShapePair`] (surface
/// to surface; signed for a plane). Where the closest pair is not unique or
/// the axes touch, the same care applies as there.
#[derive(Debug, Clone)]
pub struct DistanceTask {
    pair: ShapePair,
    target: f64,
    gains: TaskGains,
    last: Option<Separation>,
}

gains_setters!(DistanceTask);

impl DistanceTask {
    /// Holds `a` and `b` at `target` \[m\], gain 1 \[1/s\], weight 1.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite target or a pair
    /// [`ShapePair::new`] refuses.
    pub fn new(a: Shape, b: Shape, target: f64) -> Result<Self, TaskError> {
        check_target(target)?;
        Ok(Self {
            pair: ShapePair::new(a, b)?,
            target,
            gains: TaskGains::default(),
            last: None,
        })
    }

    /// The target distance \[m\].
    pub fn target(&self) -> f64 {
        self.target
    }

    /// Sets the target distance \[m\].
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite value.
    pub fn set_target(&mut self, target: f64) -> Result<(), TaskError> {
        check_target(target)?;
        self.target = target;
        Ok(())
    }

    /// The separation of the last evaluation.
    pub fn last_separation(&self) -> Option<&Separation> {
        self.last.as_ref()
    }
}

fn check_target(target: f64) -> Result<(), TaskError> {
    if target.is_finite() {
        Ok(())
    } else {
        Err(TaskError::InvalidParameter {
            name: "target distance",
            reason: "must be finite [m]",
        })
    }
}

impl Task for DistanceTask {
    fn dim(&self) -> usize {
        1
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        Ok(self.pair.prepare(model)?)
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        mut jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        let sep = self.pair.separation(state)?;
        self.last = Some(sep);
        error[0] = sep.distance - self.target;
        for (j, v) in self.pair.jacobian_row(state, &sep)?.iter().enumerate() {
            jacobian[(0, j)] = *v;
        }
        Ok(())
    }

    super::task_gains!();

    fn name(&self) -> &str {
        "distance"
    }
}

use nalgebra::Vector3;

use super::{Constraint, ConstraintContext, ConstraintKind, ConstraintRows};
use crate::model::Model;
use crate::tasks::shaft::{ShaftJacobians, check_trocar};
use crate::tasks::{Shaft, TaskError};

/// Keeps a shaft's insertion depth past the trocar inside `[min, max]`
/// \[m\], velocity-damper style (one row):
///
/// `gain (min - d_ins) <= J_ins qdot <= gain (max - d_ins)`
///
/// with `d_ins = (p_post - p_trocar) . s` and
/// `J_ins = s^T J_post + (p_post - p_trocar)^T ds/dq` (see [`Shaft`]).
/// Inside the band the depth may approach a bound no faster than
/// `gain * distance`; outside it is driven back at that rate. Without it the
/// seed paper's formulation lets a visual task pull the endoscope out of the
/// patient (zooming out also shrinks the pixel error) while the RCM line
/// error stays small. Hard by default.
#[derive(Debug, Clone)]
pub struct InsertionDepthConstraint {
    shaft: Shaft,
    trocar: Vector3<f64>,
    min: f64,
    max: f64,
    gain: f64,
    kind: ConstraintKind,
    jac: ShaftJacobians,
}

impl InsertionDepthConstraint {
    /// Default damper gain \[1/s\].
    pub const DEFAULT_GAIN: f64 = 20.0;

    /// Depth bounds `min < max` \[m\] past `trocar` \[m\] (base frame), damper
    /// gain [`Self::DEFAULT_GAIN`].
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for non-finite values or `min >= max`.
    pub fn new(shaft: Shaft, trocar: Vector3<f64>, min: f64, max: f64) -> Result<Self, TaskError> {
        check_trocar(&trocar)?;
        if !(min.is_finite() && max.is_finite() && min < max) {
            return Err(TaskError::InvalidParameter {
                name: "insertion depth bounds",
                reason: "must be finite with min < max",
            });
        }
        Ok(Self {
            shaft,
            trocar,
            min,
            max,
            gain: Self::DEFAULT_GAIN,
            kind: ConstraintKind::Hard,
            jac: ShaftJacobians::new(0),
        })
    }

    /// Sets the damper gain \[1/s\].
    ///
    /// # Errors
    /// [`TaskError::InvalidGain`] unless finite and > 0.
    pub fn with_gain(mut self, gain: f64) -> Result<Self, TaskError> {
        self.gain = super::damper_gain(gain)?;
        Ok(self)
    }

    /// Makes the row soft with slack weight `weight`.
    ///
    /// # Errors
    /// [`TaskError::InvalidWeight`] unless finite and > 0.
    pub fn soft(mut self, weight: f64) -> Result<Self, TaskError> {
        self.kind = ConstraintKind::soft(weight)?;
        Ok(self)
    }

    /// The bounds `(min, max)` \[m\].
    pub fn bounds(&self) -> (f64, f64) {
        (self.min, self.max)
    }
}

impl Constraint for InsertionDepthConstraint {
    fn dim(&self) -> usize {
        1
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        self.shaft.check(model)?;
        self.jac = ShaftJacobians::new(model.nv());
        Ok(())
    }

    fn evaluate(
        &mut self,
        context: &ConstraintContext<'_>,
        mut rows: ConstraintRows<'_>,
    ) -> Result<(), TaskError> {
        let g = self
            .jac
            .evaluate(context.state, &self.shaft, &self.trocar)?;
        for j in 0..context.state.dof() {
            rows.a[(0, j)] = self.jac.insertion_column(&g, &self.trocar, j);
        }
        rows.lower[0] = self.gain * (self.min - g.insertion_depth);
        rows.upper[0] = self.gain * (self.max - g.insertion_depth);
        Ok(())
    }

    fn kind(&self) -> ConstraintKind {
        self.kind
    }

    fn name(&self) -> &str {
        "insertion depth"
    }
}

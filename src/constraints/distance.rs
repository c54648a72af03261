use super::{Constraint, ConstraintContext, ConstraintKind, ConstraintRows};
use crate::geometry::{Separation, Shape, ShapePair};
use crate::model::{KinematicState, Model};
use crate::tasks::TaskError;

/// Keeps two shapes at least `d_safe` apart with a velocity damper (one
/// row, Faverjon and Tournassoud 1987; Kanoun, Lamiraux, Wieber 2011;
/// Marinho et al.'s vector-field inequality, IEEE T-RO 2019, without the
/// squared distance):
///
/// `d_dot >= -eta (d - d_safe)`, i.e. `J_d qdot >= -eta (d - d_safe)`
/// \[m/s\]
///
/// with `d` and `J_d` the [`ShapePair`]'s distance and Jacobian (both
/// shapes may move). In continuous time `d - d_safe` can then shrink no
/// faster than `exp(-eta t)`, so `d_safe` is never crossed; with one
/// explicit Euler step of `dt` the gap shrinks at most by the fraction
/// `eta dt` per tick, so the rate used is `min(eta, 1/dt)` (never "close
/// more than the whole gap"). Curvature of `d` along the motion adds an
/// `O(dt^2)` term per tick: keep a small margin in `d_safe`.
///
/// * **Influence distance** `d_i > d_safe`: while `d >= d_i` the row has
///   no coefficients and an infinite bound (it constrains nothing, costs
///   no Jacobian, and stays in place: the row count is fixed and nothing
///   allocates). The bound at `d_i`, `eta (d_i - d_safe)`, should exceed
///   the approach speeds the scene can have, so switching the row on does
///   not jerk (default `d_i = d_safe + 0.05 m`).
/// * **Already closer than `d_safe`**: the row asks for separation at
///   `eta (d_safe - d)`; a hard row that cannot be met is relaxed by the
///   hierarchy with minimal violation and the level's status says so.
/// * **Hard by default**, [`DistanceConstraint::soft`] for a slack row; at
///   any level (a distance row at level 1 protects everything below it).
///
/// The normal and witness points of the last evaluation are read with
/// [`DistanceConstraint::last_separation`].
#[derive(Debug, Clone)]
pub struct DistanceConstraint {
    pair: ShapePair,
    d_safe: f64,
    influence: f64,
    gain: f64,
    kind: ConstraintKind,
    last: Option<Separation>,
}

impl DistanceConstraint {
    /// Default damper gain `eta` \[1/s\].
    pub const DEFAULT_GAIN: f64 = 20.0;
    /// Default influence distance above `d_safe` \[m\].
    pub const DEFAULT_INFLUENCE_MARGIN: f64 = 0.05;

    /// Keeps shapes `a` and `b` at least `d_safe` \[m\] apart (surface to
    /// surface), gain [`Self::DEFAULT_GAIN`], influence distance
    /// `d_safe + DEFAULT_INFLUENCE_MARGIN`, hard.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite `d_safe` or a pair
    /// [`ShapePair::new`] refuses.
    pub fn new(a: Shape, b: Shape, d_safe: f64) -> Result<Self, TaskError> {
        if !d_safe.is_finite() {
            return Err(TaskError::InvalidParameter {
                name: "safe distance",
                reason: "must be finite [m]",
            });
        }
        Ok(Self {
            pair: ShapePair::new(a, b)?,
            d_safe,
            influence: d_safe + Self::DEFAULT_INFLUENCE_MARGIN,
            gain: Self::DEFAULT_GAIN,
            kind: ConstraintKind::Hard,
            last: None,
        })
    }

    /// Sets the influence distance `d_i` \[m\]: the row acts only while
    /// `d < d_i`. `f64::INFINITY` keeps it always active.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] unless `d_i > d_safe` (NaN refused).
    pub fn with_influence(mut self, influence: f64) -> Result<Self, TaskError> {
        if influence.is_nan() || influence <= self.d_safe {
            return Err(TaskError::InvalidParameter {
                name: "influence distance",
                reason: "must be greater than the safe distance [m]",
            });
        }
        self.influence = influence;
        Ok(self)
    }

    /// Sets the damper gain `eta` \[1/s\].
    ///
    /// # Errors
    /// [`TaskError::InvalidGain`] unless finite and > 0.
    pub fn with_gain(mut self, gain: f64) -> Result<Self, TaskError> {
        self.gain = super::damper_gain(gain)?;
        Ok(self)
    }

    /// Makes the row soft with slack weight `weight` \[1/(m/s)^2\].
    ///
    /// # Errors
    /// [`TaskError::InvalidWeight`] unless finite and > 0.
    pub fn soft(mut self, weight: f64) -> Result<Self, TaskError> {
        self.kind = ConstraintKind::soft(weight)?;
        Ok(self)
    }

    /// Makes the row hard (the default).
    pub fn hard(mut self) -> Self {
        self.kind = ConstraintKind::Hard;
        self
    }

    /// `d_safe` \[m\].
    pub fn safe_distance(&self) -> f64 {
        self.d_safe
    }

    /// `d_i` \[m\].
    pub fn influence(&self) -> f64 {
        self.influence
    }

    /// The two shapes.
    pub fn pair(&self) -> &ShapePair {
        &self.pair
    }

    /// The separation of the last evaluation (`None` before the first).
    pub fn last_separation(&self) -> Option<&Separation> {
        self.last.as_ref()
    }

    /// The separation at the configuration of `state` (also remembered as
    /// the last one).
    ///
    /// # Errors
    /// As [`ShapePair::separation`].
    pub fn separation(&mut self, state: &KinematicState) -> Result<Separation, TaskError> {
        let sep = self.pair.separation(state)?;
        self.last = Some(sep);
        Ok(sep)
    }
}

impl Constraint for DistanceConstraint {
    fn dim(&self) -> usize {
        1
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        Ok(self.pair.prepare(model)?)
    }

    fn evaluate(
        &mut self,
        context: &ConstraintContext<'_>,
        mut rows: ConstraintRows<'_>,
    ) -> Result<(), TaskError> {
        let state = context.state;
        let sep = self.separation(state)?;
        if sep.distance >= self.influence {
            return Ok(()); // no coefficients, infinite bounds
        }
        for (j, v) in self.pair.jacobian_row(state, &sep)?.iter().enumerate() {
            rows.a[(0, j)] = *v;
        }
        let rate = self.gain.min(1.0 / context.dt);
        rows.lower[0] = -rate * (sep.distance - self.d_safe);
        Ok(())
    }

    fn kind(&self) -> ConstraintKind {
        self.kind
    }

    fn name(&self) -> &str {
        "distance"
    }
}

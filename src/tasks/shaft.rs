//! A rigid shaft through a trocar: the geometry shared by the RCM task and
//! the insertion-depth constraint.
//!
//! The shaft is the line through two points fixed on the model, `p_pre`
//! (e.g. the flange origin) and `p_post` (e.g. the endoscope tip), each on
//! any frame. With `p_s = p_post - p_pre`, `s = p_s / |p_s|` (pointing from
//! pre to post), `p_r = p_trocar - p_pre` and `lambda = p_r . s`:
//!
//! * RCM point (closest point of the shaft line to the trocar, seed paper
//!   eq. 1): `p_rcm = p_pre + lambda s` \[m\];
//! * RCM error vector: `e_v = p_rcm - p_trocar = -(I - s s^T) p_r` \[m\],
//!   orthogonal to the shaft;
//! * insertion depth (tip past the trocar along the shaft):
//!   `d_ins = (p_post - p_trocar) . s` \[m\].
//!
//! Derivatives, with `J_pre`, `J_post` the 3 x dof point Jacobians:
//!
//! * `ds/dq = (I - s s^T)(J_post - J_pre) / |p_s|` (the seed paper's eq. 3
//!   prints `J_pre - J_post`; with `s` pointing from pre to post that sign
//!   fails a finite-difference check);
//! * `dp_rcm/dq = (I - s s^T) J_pre + (s p_r^T + lambda I) ds/dq` (eq. 2);
//! * `dd_ins/dq = s^T J_post + (p_post - p_trocar)^T ds/dq`.

use nalgebra::Vector3;

use super::{FramePoint, TaskError, check_finite3};
use crate::model::KinematicState;

/// The shaft through two points fixed on the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shaft {
    /// The point before the trocar (shaft base), `p_pre`.
    pub pre: FramePoint,
    /// The point after the trocar (shaft tip), `p_post`.
    pub post: FramePoint,
}

/// The shaft's geometry at one configuration (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShaftGeometry {
    /// `p_pre` \[m\], base frame.
    pub pre: Vector3<f64>,
    /// `p_post` \[m\], base frame.
    pub post: Vector3<f64>,
    /// Unit shaft direction `s`, from pre to post.
    pub direction: Vector3<f64>,
    /// `|p_post - p_pre|` \[m\].
    pub length: f64,
    /// `p_r = p_trocar - p_pre` \[m\].
    pub to_trocar: Vector3<f64>,
    /// `lambda = p_r . s`: distance along the shaft from `p_pre` to the RCM
    /// point \[m\].
    pub lambda: f64,
    /// The RCM point `p_rcm` \[m\].
    pub rcm_point: Vector3<f64>,
    /// `e_v = p_rcm - p_trocar` \[m\].
    pub rcm_error: Vector3<f64>,
    /// `d_ins = (p_post - p_trocar) . s` \[m\].
    pub insertion_depth: f64,
}

impl Shaft {
    /// A shaft from `pre` to `post`.
    pub fn new(pre: FramePoint, post: FramePoint) -> Self {
        Self { pre, post }
    }

    /// Checks that both points' frames are frames of `model`.
    pub(crate) fn check(&self, model: &crate::model::Model) -> Result<(), TaskError> {
        super::check_frames(model, &[self.pre.frame, self.post.frame])
    }

    /// The geometry at the configuration of `state` for a trocar at
    /// `trocar` \[m\] (base frame).
    ///
    /// # Errors
    /// [`TaskError::ZeroLengthShaft`];
    /// [`TaskError::TrocarNotAlongShaft`] for a trocar that is not in front
    /// of `p_pre` along the shaft (`lambda <= 0`, e.g. the trocar on the
    /// shaft's base point: the shaft would pivot about its own end);
    /// [`TaskError::Model`] for frames of another model.
    pub fn geometry(
        &self,
        state: &KinematicState,
        trocar: &Vector3<f64>,
    ) -> Result<ShaftGeometry, TaskError> {
        let pre = state.point_position(self.pre.frame, &self.pre.point)?;
        let post = state.point_position(self.post.frame, &self.post.point)?;
        let p_s = post - pre;
        let length = p_s.norm();
        if length.is_nan() || length <= 0.0 {
            return Err(TaskError::ZeroLengthShaft);
        }
        let s = p_s / length;
        let to_trocar = trocar - pre;
        let lambda = to_trocar.dot(&s);
        if lambda.is_nan() || lambda <= 0.0 {
            return Err(TaskError::TrocarNotAlongShaft { lambda });
        }
        let rcm_point = pre + lambda * s;
        Ok(ShaftGeometry {
            pre,
            post,
            direction: s,
            length,
            to_trocar,
            lambda,
            rcm_point,
            rcm_error: rcm_point - trocar,
            insertion_depth: (post - trocar).dot(&s),
        })
    }
}

/// Scratch Jacobians of a shaft: `J_pre`, `J_post` and `ds/dq` (3 x dof
/// each, one vector per joint column), allocated once.
#[derive(Debug, Clone)]
pub(crate) struct ShaftJacobians {
    pub(crate) pre: Vec<Vector3<f64>>,
    pub(crate) post: Vec<Vector3<f64>>,
    pub(crate) ds: Vec<Vector3<f64>>,
}

impl ShaftJacobians {
    pub(crate) fn new(dof: usize) -> Self {
        Self {
            pre: vec![Vector3::zeros(); dof],
            post: vec![Vector3::zeros(); dof],
            ds: vec![Vector3::zeros(); dof],
        }
    }

    /// Fills `J_pre`, `J_post`, `ds/dq` and returns the geometry.
    pub(crate) fn evaluate(
        &mut self,
        state: &KinematicState,
        shaft: &Shaft,
        trocar: &Vector3<f64>,
    ) -> Result<ShaftGeometry, TaskError> {
        super::check_scratch(
            "shaft scratch (call prepare with the model)",
            state.dof(),
            self.pre.len(),
        )?;
        let g = shaft.geometry(state, trocar)?;
        state.point_jacobian_columns(shaft.pre.frame, &shaft.pre.point, &mut self.pre)?;
        state.point_jacobian_columns(shaft.post.frame, &shaft.post.point, &mut self.post)?;
        let s = g.direction;
        for ((ds, post), pre) in self.ds.iter_mut().zip(&self.post).zip(&self.pre) {
            let d = post - pre;
            *ds = (d - s * s.dot(&d)) / g.length;
        }
        Ok(g)
    }
}

pub(crate) fn check_trocar(trocar: &Vector3<f64>) -> Result<(), TaskError> {
    check_finite3(trocar, "trocar point")
}

impl ShaftJacobians {
    /// Column `j` of `dd_ins/dq = s^T J_post + (p_post - p_trocar)^T ds/dq`.
    pub(crate) fn insertion_column(
        &self,
        g: &ShaftGeometry,
        trocar: &Vector3<f64>,
        j: usize,
    ) -> f64 {
        g.direction.dot(&self.post[j]) + (g.post - trocar).dot(&self.ds[j])
    }
}

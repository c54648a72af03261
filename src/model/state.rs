//! Forward kinematics and Jacobians for one joint configuration.

use std::sync::Arc;

use faer::MatMut;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use super::{FrameId, JointKind, Model, ModelError};

/// Axes in which a frame Jacobian is expressed (the reference point is always
/// the frame origin).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JacobianFrame {
    /// Linear and angular velocity in base-frame axes (Pinocchio's
    /// `LOCAL_WORLD_ALIGNED`).
    WorldAligned,
    /// Linear and angular velocity in the frame's own axes (Pinocchio's
    /// `LOCAL`).
    Local,
}

/// Frame poses of a [`Model`] at one configuration.
///
/// Created once (this allocates), then [`KinematicState::update`] and every
/// query run without heap allocation.
#[derive(Debug, Clone)]
pub struct KinematicState {
    model: Arc<Model>,
    q: Vec<f64>,
    /// `base_from_frame` of every frame.
    poses: Vec<Isometry3<f64>>,
    /// Joint axis of each movable joint in base axes.
    axes: Vec<Vector3<f64>>,
    /// A point on each joint axis (the joint frame origin), in the base frame.
    anchors: Vec<Vector3<f64>>,
}

impl KinematicState {
    /// Creates the state of `model` at q = 0.
    pub fn new(model: Arc<Model>) -> Self {
        let n = model.dof();
        let mut state = Self {
            q: vec![0.0; n],
            poses: vec![Isometry3::identity(); model.frames.len()],
            axes: vec![Vector3::zeros(); n],
            anchors: vec![Vector3::zeros(); n],
            model,
        };
        state.forward();
        state
    }

    /// The model this state belongs to.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.q.len()
    }

    /// The configuration of the last [`update`](Self::update) \[rad\] or \[m\].
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// Sets the configuration and recomputes every frame pose.
    ///
    /// # Errors
    /// [`ModelError::WrongLength`], [`ModelError::NonFiniteJoint`]; the state
    /// is unchanged then.
    pub fn update(&mut self, q: &[f64]) -> Result<(), ModelError> {
        self.model.check_configuration(q)?;
        self.q.copy_from_slice(q);
        self.forward();
        Ok(())
    }

    fn forward(&mut self) {
        let model = &*self.model;
        for (i, frame) in model.frames.iter().enumerate() {
            let Some(parent) = frame.parent else {
                self.poses[i] = Isometry3::identity();
                continue;
            };
            let joint_pose = self.poses[parent] * frame.origin;
            self.poses[i] = match frame.joint {
                None => joint_pose,
                Some(j) => {
                    let joint = &model.joints[j];
                    let q = self.q[j];
                    let axis = joint_pose.rotation * joint.axis.into_inner();
                    self.axes[j] = axis;
                    self.anchors[j] = joint_pose.translation.vector;
                    // joint_pose * motion, with the motion's zero part left out.
                    match joint.kind {
                        JointKind::Revolute | JointKind::Continuous => Isometry3::from_parts(
                            joint_pose.translation,
                            joint_pose.rotation * UnitQuaternion::from_axis_angle(&joint.axis, q),
                        ),
                        JointKind::Prismatic => Isometry3::from_parts(
                            Translation3::from(joint_pose.translation.vector + axis * q),
                            joint_pose.rotation,
                        ),
                    }
                }
            };
        }
    }

    /// `base_from_frame`: the pose of `frame` in the base frame.
    ///
    /// # Errors
    /// [`ModelError::InvalidFrameId`].
    pub fn frame_pose(&self, frame: FrameId) -> Result<&Isometry3<f64>, ModelError> {
        self.model.frame(frame)?;
        Ok(&self.poses[frame.0])
    }

    /// Position in the base frame \[m\] of a point given in `frame` coordinates.
    ///
    /// # Errors
    /// [`ModelError::InvalidFrameId`].
    pub fn point_position(
        &self,
        frame: FrameId,
        point_in_frame: &Vector3<f64>,
    ) -> Result<Vector3<f64>, ModelError> {
        Ok((self.frame_pose(frame)? * Point3::from(*point_in_frame)).coords)
    }

    /// Writes the 6 x dof Jacobian of `frame` (reference point: its origin;
    /// linear rows first) expressed in the axes chosen by `axes`.
    ///
    /// # Errors
    /// [`ModelError::InvalidFrameId`], [`ModelError::OutputShape`].
    pub fn frame_jacobian_into(
        &self,
        frame: FrameId,
        axes: JacobianFrame,
        mut out: MatMut<'_, f64>,
    ) -> Result<(), ModelError> {
        let f = self.model.frame(frame)?;
        self.check_shape(&out, 6)?;
        let pose = &self.poses[frame.0];
        let p = pose.translation.vector;
        let to_local = pose.rotation.inverse().to_rotation_matrix();
        for j in 0..self.dof() {
            let (mut lin, mut ang) = if j < f.joints_before {
                self.column(j, &p)
            } else {
                (Vector3::zeros(), Vector3::zeros())
            };
            if axes == JacobianFrame::Local {
                lin = to_local * lin;
                ang = to_local * ang;
            }
            let values = [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z];
            for (o, v) in out.as_mut().col_mut(j).iter_mut().zip(values) {
                *o = v;
            }
        }
        Ok(())
    }

    /// Writes the 3 x dof Jacobian of the base-frame position \[m\] of a point
    /// fixed on `frame` (given in `frame` coordinates), in base axes.
    ///
    /// # Errors
    /// [`ModelError::InvalidFrameId`], [`ModelError::OutputShape`].
    pub fn point_jacobian_into(
        &self,
        frame: FrameId,
        point_in_frame: &Vector3<f64>,
        mut out: MatMut<'_, f64>,
    ) -> Result<(), ModelError> {
        let f = self.model.frame(frame)?;
        self.check_shape(&out, 3)?;
        let p = (self.poses[frame.0] * Point3::from(*point_in_frame)).coords;
        for j in 0..self.dof() {
            let lin = if j < f.joints_before {
                self.column(j, &p).0
            } else {
                Vector3::zeros()
            };
            for (o, v) in out.as_mut().col_mut(j).iter_mut().zip(lin.iter()) {
                *o = *v;
            }
        }
        Ok(())
    }

    /// [`point_jacobian_into`](Self::point_jacobian_into) as one vector per
    /// joint column (for the tasks' own scratch; `out.len()` must be the
    /// number of joints).
    pub(crate) fn point_jacobian_columns(
        &self,
        frame: FrameId,
        point_in_frame: &Vector3<f64>,
        out: &mut [Vector3<f64>],
    ) -> Result<(), ModelError> {
        let f = self.model.frame(frame)?;
        if out.len() != self.dof() {
            return Err(ModelError::OutputShape {
                expected_rows: 3,
                expected_cols: self.dof(),
                rows: 3,
                cols: out.len(),
            });
        }
        let p = (self.poses[frame.0] * Point3::from(*point_in_frame)).coords;
        for (j, col) in out.iter_mut().enumerate() {
            *col = if j < f.joints_before {
                self.column(j, &p).0
            } else {
                Vector3::zeros()
            };
        }
        Ok(())
    }

    /// Linear and angular velocity of a point `p` (base frame) per unit
    /// velocity of joint `j`, for a point moved by that joint.
    fn column(&self, j: usize, p: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let a = self.axes[j];
        match self.model.joints[j].kind {
            JointKind::Revolute | JointKind::Continuous => (a.cross(&(p - self.anchors[j])), a),
            JointKind::Prismatic => (a, Vector3::zeros()),
        }
    }

    fn check_shape(&self, out: &MatMut<'_, f64>, rows: usize) -> Result<(), ModelError> {
        if out.nrows() != rows || out.ncols() != self.dof() {
            return Err(ModelError::OutputShape {
                expected_rows: rows,
                expected_cols: self.dof(),
                rows: out.nrows(),
                cols: out.ncols(),
            });
        }
        Ok(())
    }
}

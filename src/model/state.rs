//! Forward kinematics and Jacobians for one configuration.
//!
//! One pass over the frames in model order (parents first) computes every
//! pose, O(frames). A frame Jacobian walks from the frame up to the base and
//! writes only the columns of the joints on that path, O(depth); every other
//! column is exactly zero.

use std::sync::Arc;

use faer::MatMut;
use nalgebra::{
    Isometry3, Matrix3, Point3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3,
};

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

/// Axes in which a relative Jacobian (frame `a` relative to frame `b`) is
/// expressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RelativeAxes {
    /// In `a`'s own axes: the body twist of `b_from_a` (pink's and mink's
    /// `RelativeFrameTask` Jacobian, `J_a - Ad(a_from_b) J_b` in local
    /// Jacobians).
    Frame,
    /// In the reference frame `b`'s axes: the time derivative of `a`'s
    /// position in `b` and `a`'s angular velocity relative to `b`, both as
    /// `b` sees them.
    Reference,
    /// In base-frame axes.
    WorldAligned,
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
    /// Axis of each one-entry joint in base axes.
    axes: Vec<Vector3<f64>>,
    /// A point on each one-entry joint's axis (its frame origin), in the base
    /// frame.
    anchors: Vec<Vector3<f64>>,
    /// Per frame, the shape of its origin; per joint, of its axis (see
    /// [`Shapes`]).
    shapes: Arc<Shapes>,
}

/// What [`KinematicState`] takes from its model once, for every update
/// and Jacobian after.
///
/// Most URDF origins carry no rotation (`rpy="0 0 0"`) and most joints turn
/// about a coordinate axis; the products with such an origin or a joint's
/// quaternion skip their terms that multiply an exact zero, which gives the
/// same values as the full products (a zero's sign aside). A Jacobian
/// visits the joints between its frame and the base, from one joint to the
/// next above it instead of through every fixed frame between.
#[derive(Debug)]
struct Shapes {
    origins: Vec<OriginShape>,
    axes: Vec<AxisShape>,
    /// Per frame, the nearest joint at or above it; per joint, the next
    /// joint above it.
    first_joint: Vec<Option<usize>>,
    parent_joint: Vec<Option<usize>>,
}

impl Shapes {
    fn of(model: &Model) -> Self {
        let origins = model
            .frames
            .iter()
            .map(|f| {
                let q = f.origin.rotation.quaternion();
                if (q.w, q.i, q.j, q.k) != (1.0, 0.0, 0.0, 0.0) {
                    OriginShape::General
                } else if f.origin.translation.vector == Vector3::zeros() {
                    OriginShape::Identity
                } else {
                    OriginShape::Translation
                }
            })
            .collect();
        let axes = model
            .joints
            .iter()
            .map(|j| match (j.axis.x, j.axis.y, j.axis.z) {
                (1.0, 0.0, 0.0) => AxisShape::X,
                (0.0, 1.0, 0.0) => AxisShape::Y,
                (0.0, 0.0, 1.0) => AxisShape::Z,
                _ => AxisShape::General,
            })
            .collect();
        // (Parents precede their children.)
        let mut first_joint: Vec<Option<usize>> = Vec::with_capacity(model.frames.len());
        let mut parent_joint = vec![None; model.joints.len()];
        for frame in &model.frames {
            let up = frame.parent.and_then(|p| first_joint[p]);
            if let Some(j) = frame.joint {
                parent_joint[j] = up;
            }
            first_joint.push(frame.joint.or(up));
        }
        Self {
            origins,
            axes,
            first_joint,
            parent_joint,
        }
    }
}

/// A frame's `parent_from_frame` before the joint motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum OriginShape {
    /// The identity.
    Identity,
    /// A translation alone.
    Translation,
    /// Anything else.
    General,
}

/// A joint's axis in its frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum AxisShape {
    /// `+x`, `+y` or `+z`.
    X,
    Y,
    Z,
    /// Anything else.
    General,
}

/// `parent * origin` for an origin of shape `shape`.
#[inline(always)]
fn compose_origin(
    parent: &Isometry3<f64>,
    origin: &Isometry3<f64>,
    shape: OriginShape,
) -> Isometry3<f64> {
    match shape {
        OriginShape::Identity => *parent,
        // (nalgebra's product: the shift, then the rotations' product,
        // here with the identity.)
        OriginShape::Translation => Isometry3::from_parts(
            Translation3::from(
                parent.translation.vector + parent.rotation * origin.translation.vector,
            ),
            parent.rotation,
        ),
        OriginShape::General => parent * origin,
    }
}

/// `r * axis` for an axis of shape `shape`: nalgebra's `t = 2 v x a`,
/// `t w + v x t + a` with the products by `a`'s zeros left out.
#[inline(always)]
fn rotate_axis(r: &UnitQuaternion<f64>, axis: &Vector3<f64>, shape: AxisShape) -> Vector3<f64> {
    let (w, v) = (r.w, r.imag());
    match shape {
        AxisShape::X => {
            let (ty, tz) = (v.z * 2.0, -v.y * 2.0);
            Vector3::new(
                (v.y * tz - v.z * ty) + 1.0,
                ty * w - v.x * tz,
                tz * w + v.x * ty,
            )
        }
        AxisShape::Y => {
            let (tx, tz) = (-v.z * 2.0, v.x * 2.0);
            Vector3::new(
                tx * w + v.y * tz,
                (v.z * tx - v.x * tz) + 1.0,
                tz * w - v.y * tx,
            )
        }
        AxisShape::Z => {
            let (tx, ty) = (v.y * 2.0, -v.x * 2.0);
            Vector3::new(
                tx * w - v.z * ty,
                ty * w + v.z * tx,
                (v.x * ty - v.y * tx) + 1.0,
            )
        }
        AxisShape::General => r * axis,
    }
}

/// `r * UnitQuaternion::from_axis_angle(axis, angle)` for an axis of shape
/// `shape`: nalgebra's Hamilton product with the joint quaternion's two
/// zero parts left out.
#[inline(always)]
fn turn(
    r: &UnitQuaternion<f64>,
    axis: &Vector3<f64>,
    shape: AxisShape,
    angle: f64,
) -> UnitQuaternion<f64> {
    let (s, c) = (angle / 2.0).sin_cos();
    let (w, i, j, k) = (r.w, r.i, r.j, r.k);
    let q = match shape {
        AxisShape::X => Quaternion::new(w * c - i * s, w * s + i * c, j * c + k * s, k * c - j * s),
        AxisShape::Y => Quaternion::new(w * c - j * s, i * c - k * s, w * s + j * c, i * s + k * c),
        AxisShape::Z => Quaternion::new(w * c - k * s, i * c + j * s, j * c - i * s, w * s + k * c),
        AxisShape::General => {
            return r * UnitQuaternion::from_axis_angle(&Unit::new_unchecked(*axis), angle);
        }
    };
    UnitQuaternion::new_unchecked(q)
}

impl KinematicState {
    /// Creates the state of `model` at its neutral configuration
    /// ([`Model::neutral`]).
    pub fn new(model: Arc<Model>) -> Self {
        let n = model.joints.len();
        let mut state = Self {
            q: model.neutral(),
            poses: vec![Isometry3::identity(); model.frames.len()],
            axes: vec![Vector3::zeros(); n],
            anchors: vec![Vector3::zeros(); n],
            shapes: Arc::new(Shapes::of(&model)),
            model,
        };
        state.forward();
        state
    }

    /// The model this state belongs to.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// Number of velocity entries ([`Model::nv`]): the Jacobians' columns.
    pub fn dof(&self) -> usize {
        self.model.nv
    }

    /// The configuration of the last [`update`](Self::update) (`nq`
    /// entries).
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// Sets the configuration and recomputes every frame pose. A
    /// configuration outside the joint limits is accepted (the hierarchy's
    /// limits bring it back); see [`Model::check_configuration`] to refuse one.
    ///
    /// # Errors
    /// [`ModelError::WrongLength`], [`ModelError::NonFiniteJoint`],
    /// [`ModelError::NonUnitQuaternion`]; the state is unchanged then.
    pub fn update(&mut self, q: &[f64]) -> Result<(), ModelError> {
        self.model.check_q_shape(q)?;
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
            let joint_pose =
                compose_origin(&self.poses[parent], &frame.origin, self.shapes.origins[i]);
            let Some(j) = frame.joint else {
                self.poses[i] = joint_pose;
                continue;
            };
            let joint = &model.joints[j];
            let s = joint.q_start;
            self.poses[i] = match joint.kind {
                JointKind::Revolute | JointKind::Continuous | JointKind::Prismatic => {
                    let q = match joint.mimic {
                        None => self.q[s],
                        Some(m) => m.multiplier * self.q[s] + m.offset,
                    };
                    let shape = self.shapes.axes[j];
                    let axis = rotate_axis(&joint_pose.rotation, &joint.axis, shape);
                    self.axes[j] = axis;
                    self.anchors[j] = joint_pose.translation.vector;
                    if joint.axis == Vector3::zeros() {
                        joint_pose
                    } else if joint.kind == JointKind::Prismatic {
                        Isometry3::from_parts(
                            Translation3::from(joint_pose.translation.vector + axis * q),
                            joint_pose.rotation,
                        )
                    } else {
                        // joint_pose * motion, with the motion's zero part left out.
                        Isometry3::from_parts(
                            joint_pose.translation,
                            turn(&joint_pose.rotation, &joint.axis, shape, q),
                        )
                    }
                }
                JointKind::FreeFlyer => {
                    let q = &self.q[s..s + 7];
                    let rotation =
                        UnitQuaternion::from_quaternion(Quaternion::new(q[6], q[3], q[4], q[5]));
                    joint_pose
                        * Isometry3::from_parts(Translation3::new(q[0], q[1], q[2]), rotation)
                }
                JointKind::Planar => {
                    let q = &self.q[s..s + 3];
                    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[2]);
                    joint_pose * Isometry3::from_parts(Translation3::new(q[0], q[1], 0.0), rotation)
                }
            };
        }
    }

    pub(crate) fn pose_unchecked(&self, frame: usize) -> &Isometry3<f64> {
        &self.poses[frame]
    }

    /// `base_from_frame`: the pose of `frame` in the base frame.
    ///
    /// # Errors
    /// [`ModelError::InvalidFrameId`].
    pub fn frame_pose(&self, frame: FrameId) -> Result<&Isometry3<f64>, ModelError> {
        self.model.frame(frame)?;
        Ok(&self.poses[frame.index])
    }

    /// `b_from_a`: the pose of frame `a` in frame `b`.
    ///
    /// # Errors
    /// [`ModelError::InvalidFrameId`].
    pub fn relative_pose(&self, a: FrameId, b: FrameId) -> Result<Isometry3<f64>, ModelError> {
        Ok(self.frame_pose(b)?.inverse() * self.frame_pose(a)?)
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

    /// Writes the 6 x nv Jacobian of `frame` (reference point: its origin;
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
        self.model.frame(frame)?;
        self.check_shape(&out, 6)?;
        zero_columns::<6>(&mut out);
        let pose = &self.poses[frame.index];
        let p = pose.translation.vector;
        let to_local = pose.rotation.inverse().to_rotation_matrix();
        self.walk_up(frame.index, |j| {
            self.columns(j, &p, |c, mut lin, mut ang| {
                if axes == JacobianFrame::Local {
                    lin = to_local * lin;
                    ang = to_local * ang;
                }
                add6(&mut out, c, &lin, &ang, 1.0);
            });
        });
        Ok(())
    }

    /// Writes the 6 x nv Jacobian of frame `a` relative to frame `b`: it maps
    /// `v` to the linear velocity of `a`'s origin and the angular velocity of
    /// `a`, both as seen by an observer fixed to `b` (linear rows first),
    /// expressed in the axes chosen by `axes`. The columns of the joints that
    /// move `a` and `b` together (from the base to their common ancestor, a
    /// floating base included) are exactly zero.
    ///
    /// # Errors
    /// [`ModelError::InvalidFrameId`], [`ModelError::OutputShape`].
    pub fn relative_frame_jacobian_into(
        &self,
        a: FrameId,
        b: FrameId,
        axes: RelativeAxes,
        mut out: MatMut<'_, f64>,
    ) -> Result<(), ModelError> {
        self.model.frame(a)?;
        self.model.frame(b)?;
        self.check_shape(&out, 6)?;
        zero_columns::<6>(&mut out);
        let p = self.poses[a.index].translation.vector;
        let rotate: Matrix3<f64> = match axes {
            RelativeAxes::Frame => self.poses[a.index]
                .rotation
                .inverse()
                .to_rotation_matrix()
                .into_inner(),
            RelativeAxes::Reference => self.poses[b.index]
                .rotation
                .inverse()
                .to_rotation_matrix()
                .into_inner(),
            RelativeAxes::WorldAligned => Matrix3::identity(),
        };
        // Relative to b, a joint on a's side moves a's origin p as it would
        // alone; a joint on b's side moves b, which moves p the opposite way:
        // minus its column taken at p. The shared joints cancel and are left out.
        let frames = &self.model.frames;
        let (mut ia, mut ib) = (a.index, b.index);
        let side = |frame: usize, sign: f64, out: &mut MatMut<'_, f64>| {
            if let Some(j) = frames[frame].joint {
                self.columns(j, &p, |c, lin, ang| {
                    add6(out, c, &(rotate * lin), &(rotate * ang), sign)
                });
            }
        };
        while ia != ib {
            if frames[ia].depth >= frames[ib].depth {
                side(ia, 1.0, &mut out);
                ia = frames[ia].parent.expect("deeper than another frame");
            } else {
                side(ib, -1.0, &mut out);
                ib = frames[ib].parent.expect("deeper than another frame");
            }
        }
        Ok(())
    }

    /// Writes the 3 x nv Jacobian of the base-frame position \[m\] of a point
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
        self.model.frame(frame)?;
        self.check_shape(&out, 3)?;
        zero_columns::<3>(&mut out);
        let p = (self.poses[frame.index] * Point3::from(*point_in_frame)).coords;
        self.walk_up(frame.index, |j| {
            self.columns(j, &p, |c, lin, _| {
                for (r, v) in lin.iter().enumerate() {
                    out[(r, c)] += v;
                }
            });
        });
        Ok(())
    }

    /// The centre of mass of the model's links, in the base frame \[m\]:
    ///
    /// ```text
    /// c(q) = sum_i m_i p_i(q) / M,    M = sum_i m_i
    /// ```
    ///
    /// with `m_i` the mass of link `i` \[kg\] and `p_i` its centre of mass
    /// ([`Inertial::center_of_mass`](super::Inertial::center_of_mass), in
    /// the link frame) placed in the base frame, over the links of
    /// [`Model::inertials`] ([`Model::total_mass`] says which count).
    /// Pinocchio's `centerOfMass`, except that the links fixed to the base
    /// frame count too (see [`Model::total_mass`]; on a free flyer they
    /// agree). O(links); does not allocate.
    ///
    /// # Errors
    /// [`ModelError::Massless`] when the total mass is zero (no link has
    /// mass), [`ModelError::NonFiniteResult`] when the weighted sum
    /// overflows.
    pub fn center_of_mass(&self) -> Result<Vector3<f64>, ModelError> {
        let model = &*self.model;
        if model.total_mass <= 0.0 {
            return Err(ModelError::Massless);
        }
        let mut moment = Vector3::zeros();
        for (f, inertial) in &model.inertials {
            moment +=
                (self.poses[*f] * Point3::from(inertial.center_of_mass)).coords * inertial.mass;
        }
        let c = moment / model.total_mass;
        match c.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(ModelError::NonFiniteResult {
                operation: "center of mass",
                index,
            }),
            None => Ok(c),
        }
    }

    /// Writes the 3 x nv Jacobian of the centre of mass
    /// ([`center_of_mass`](Self::center_of_mass)) in base axes \[m per unit
    /// of `v`\]: the mass-weighted mean of the point Jacobians of the links'
    /// centres of mass,
    ///
    /// ```text
    /// J_c(q) = sum_i m_i J_p(link i, p_i)(q) / M
    /// ```
    ///
    /// (Pinocchio's `jacobianCenterOfMass` times its moving mass over
    /// [`Model::total_mass`]: equal on a free flyer). Columns of joints that move no
    /// mass are exactly zero. O(sum of the massive links' depths); does not
    /// allocate.
    ///
    /// # Errors
    /// [`ModelError::OutputShape`] unless `out` is 3 x nv,
    /// [`ModelError::Massless`] when the total mass is zero.
    pub fn center_of_mass_jacobian_into(&self, mut out: MatMut<'_, f64>) -> Result<(), ModelError> {
        self.check_shape(&out, 3)?;
        let model = &*self.model;
        if model.total_mass <= 0.0 {
            return Err(ModelError::Massless);
        }
        zero_columns::<3>(&mut out);
        for &(f, inertial) in &model.inertials {
            if inertial.mass == 0.0 {
                continue;
            }
            let weight = inertial.mass / model.total_mass;
            let p = (self.poses[f] * Point3::from(inertial.center_of_mass)).coords;
            self.walk_up(f, |j| {
                self.columns(j, &p, |c, lin, _| {
                    for (r, v) in lin.iter().enumerate() {
                        out[(r, c)] += weight * v;
                    }
                });
            });
        }
        Ok(())
    }

    /// [`point_jacobian_into`](Self::point_jacobian_into) as one vector per
    /// column (for the tasks' own scratch; `out.len()` must be nv).
    pub(crate) fn point_jacobian_columns(
        &self,
        frame: FrameId,
        point_in_frame: &Vector3<f64>,
        out: &mut [Vector3<f64>],
    ) -> Result<(), ModelError> {
        self.model.frame(frame)?;
        if out.len() != self.dof() {
            return Err(ModelError::OutputShape {
                expected_rows: 3,
                expected_cols: self.dof(),
                rows: 3,
                cols: out.len(),
            });
        }
        out.fill(Vector3::zeros());
        let p = (self.poses[frame.index] * Point3::from(*point_in_frame)).coords;
        self.walk_up(frame.index, |j| {
            self.columns(j, &p, |c, lin, _| out[c] += lin);
        });
        Ok(())
    }

    /// Calls `f` with each joint between `frame` and the base, from
    /// `frame` up.
    fn walk_up(&self, frame: usize, mut f: impl FnMut(usize)) {
        let mut at = self.shapes.first_joint[frame];
        while let Some(j) = at {
            f(j);
            at = self.shapes.parent_joint[j];
        }
    }

    /// The Jacobian columns of joint `j` for a point `p` (base frame) it
    /// moves: `f(column, linear, angular)` per entry of `v`, in base axes.
    /// A mimic follower adds its column, times the multiplier, to its
    /// leader's.
    fn columns(
        &self,
        j: usize,
        p: &Vector3<f64>,
        mut f: impl FnMut(usize, Vector3<f64>, Vector3<f64>),
    ) {
        let joint = &self.model.joints[j];
        let c = joint.v_start;
        match joint.kind {
            JointKind::Revolute | JointKind::Continuous | JointKind::Prismatic => {
                let a = self.axes[j];
                let (lin, ang) = if joint.kind == JointKind::Prismatic {
                    (a, Vector3::zeros())
                } else {
                    (a.cross(&(p - self.anchors[j])), a)
                };
                match joint.mimic {
                    None => f(c, lin, ang),
                    Some(m) => f(c, lin * m.multiplier, ang * m.multiplier),
                }
            }
            JointKind::FreeFlyer | JointKind::Planar => {
                let child = &self.poses[self.model.joint_frame[j]];
                let r = child.rotation.to_rotation_matrix().into_inner();
                let arm = p - child.translation.vector;
                let planar = joint.kind == JointKind::Planar;
                let linear = if planar { 2 } else { 3 };
                for k in 0..linear {
                    f(c + k, r.column(k).into_owned(), Vector3::zeros());
                }
                let angular = if planar { 2..3 } else { 0..3 };
                for (n, k) in angular.enumerate() {
                    let w: Vector3<f64> = r.column(k).into_owned();
                    f(c + linear + n, w.cross(&arm), w);
                }
            }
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

/// `out <- 0` for an output of `R` rows: a fixed-size store per column
/// where the columns are contiguous (the general fill calls `memset` once
/// per column, which costs more than a six-row column's two stores).
fn zero_columns<const R: usize>(out: &mut MatMut<'_, f64>) {
    for j in 0..out.ncols() {
        match out
            .as_mut()
            .col_mut(j)
            .try_as_col_major_mut()
            .map(|c| <&mut [f64; R]>::try_from(c.as_slice_mut()))
        {
            Some(Ok(col)) => *col = [0.0; R],
            _ => out.as_mut().col_mut(j).fill(0.0),
        }
    }
}

/// `out[.., c] += sign * [lin; ang]`.
fn add6(out: &mut MatMut<'_, f64>, c: usize, lin: &Vector3<f64>, ang: &Vector3<f64>, sign: f64) {
    let values = [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z];
    for (o, v) in out.as_mut().col_mut(c).iter_mut().zip(values) {
        *o += sign * v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::test_support::Lcg;

    /// A rotation to test with: random, or (one draw in two) one with
    /// exact zero parts (the identity, a quarter or half turn about an
    /// axis, one part zero), as a model at its neutral configuration gives.
    fn rotation(rng: &mut Lcg) -> UnitQuaternion<f64> {
        let pick = rng.range(0.0, 8.0) as usize;
        let k = 1 + (rng.range(0.0, 3.0) as usize).min(2);
        let mut c = [0.0; 4];
        match pick {
            0 => c[0] = 1.0,
            1 => (c[0], c[k]) = (0.5f64.sqrt(), -(0.5f64.sqrt())),
            2 => c[k] = 1.0,
            _ => {
                for v in &mut c {
                    *v = rng.range(-1.0, 1.0);
                }
                if pick == 3 {
                    c[k] = 0.0;
                }
            }
        }
        UnitQuaternion::from_quaternion(Quaternion::new(c[0], c[1], c[2], c[3]))
    }

    fn angle(rng: &mut Lcg) -> f64 {
        match rng.range(0.0, 8.0) as usize {
            0 => 0.0,
            1 => -0.0,
            2 => std::f64::consts::PI,
            3 => rng.range(-1e-300, 1e-300),
            4 => rng.range(-1e9, 1e9),
            _ => rng.range(-7.0, 7.0),
        }
    }

    fn unit(shape: AxisShape) -> Vector3<f64> {
        match shape {
            AxisShape::X => Vector3::x(),
            AxisShape::Y => Vector3::y(),
            AxisShape::Z => Vector3::z(),
            AxisShape::General => unreachable!("a coordinate axis"),
        }
    }

    /// The products that leave out exact zeros give the values of
    /// nalgebra's full products (`==`: a zero of either sign is a zero).
    #[test]
    fn the_shaped_products_equal_the_full_ones() {
        let mut rng = Lcg(0x5eed);
        for case in 0..20_000 {
            let r = rotation(&mut rng);
            let a = angle(&mut rng);
            for shape in [AxisShape::X, AxisShape::Y, AxisShape::Z] {
                let axis = unit(shape);
                let full = r * UnitQuaternion::from_axis_angle(&Unit::new_unchecked(axis), a);
                let shaped = turn(&r, &axis, shape, a);
                assert_eq!(full.coords, shaped.coords, "case {case}: {shape:?} by {a}");
                assert_eq!(
                    r * axis,
                    rotate_axis(&r, &axis, shape),
                    "case {case}: {shape:?}"
                );
            }
            let parent = Isometry3::from_parts(
                Translation3::new(rng.range(-2.0, 2.0), rng.range(-2.0, 2.0), 0.0),
                r,
            );
            let shift = Translation3::new(rng.range(-1.0, 1.0), 0.0, rng.range(-1e3, 1e3));
            for (origin, shape) in [
                (Isometry3::identity(), OriginShape::Identity),
                (
                    Isometry3::from_parts(shift, UnitQuaternion::identity()),
                    OriginShape::Translation,
                ),
            ] {
                let shaped = compose_origin(&parent, &origin, shape);
                let full = parent * origin;
                assert_eq!(full.translation, shaped.translation, "case {case}");
                assert_eq!(full.rotation.coords, shaped.rotation.coords, "case {case}");
            }
        }
    }

    /// Origins and axes get the shapes their values say (and only those).
    #[test]
    fn shapes_follow_the_origins_and_axes() {
        let urdf = r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
            <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
              <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
            <joint name="j2" type="revolute"><parent link="b"/><child link="c"/>
              <origin xyz="0 0 0.5"/><axis xyz="0 -1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
            <joint name="j3" type="prismatic"><parent link="c"/><child link="d"/>
              <origin xyz="0.1 0 0" rpy="0 0.2 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
            </robot>"#;
        let model = Model::from_urdf_str(urdf).unwrap();
        let shapes = Shapes::of(&model);
        let by_frame = |name: &str| {
            let f = model.frame_id(name).unwrap().index;
            (
                shapes.origins[f],
                model.frames[f].joint.map(|j| shapes.axes[j]),
            )
        };
        assert_eq!(by_frame("b"), (OriginShape::Identity, Some(AxisShape::Z)));
        assert_eq!(
            by_frame("c"),
            (OriginShape::Translation, Some(AxisShape::General))
        );
        assert_eq!(by_frame("d"), (OriginShape::General, Some(AxisShape::X)));
    }
}

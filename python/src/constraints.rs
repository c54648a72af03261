//! Every constraint of `hqp::constraints`. Hard by default where the Rust
//! type is; `soft=weight` makes one a weighted objective of its level.

use hqp::constraints::Constraint;
use hqp::constraints::{
    CollisionConstraint, DeadBandZone, DistanceConstraint, ImageDeadBandConstraint,
    InsertionDepthConstraint, JointAccelerationLimit, JointPositionLimit, JointVelocityLimit,
    KeepInViewConstraint,
};
use hqp::solver::HqpBuilder;
use hqp::tasks::TaskError;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;

use crate::cell::{Cell, Constraints, HasCell, class_list};
use crate::convert::{self, Vector};
use crate::errors;
use crate::model::PyModel;
use crate::shapes::{
    PyAllowedCollisions, PyFramePoint, PyNamedShape, PyPinholeCamera, PyShaft, PyShape,
};

/// Applies an optional builder-style option.
fn opt<T, V>(t: T, v: Option<V>, f: impl FnOnce(T, V) -> Result<T, TaskError>) -> PyResult<T> {
    match v {
        Some(v) => f(t, v).map_err(errors::task),
        None => Ok(t),
    }
}

/// One Python constraint class: the struct, its cell, `enabled`, `level`
/// and the class's own members.
macro_rules! constraint_class {
    ($(#[$doc:meta])* $py:ident, $name:literal, $rust:ty, { $($body:tt)* }) => {
        $(#[$doc])*
        #[pyclass(name = $name, module = "hqp", frozen)]
        pub(crate) struct $py {
            cell: Cell<$rust, Constraints>,
        }

        impl HasCell<$rust, Constraints> for $py {
            fn cell(&self) -> &Cell<$rust, Constraints> {
                &self.cell
            }
        }

        impl $py {
            fn wrap(c: $rust) -> Self {
                Self { cell: Cell::new(c) }
            }
        }

        #[pymethods]
        impl $py {
            $($body)*

            /// Whether the constraint takes part in solves (switching
            /// allocates nothing and keeps the hierarchy's shape).
            #[getter]
            fn enabled(&self, py: Python<'_>) -> PyResult<bool> {
                self.cell.enabled(py)
            }

            #[setter]
            fn set_enabled(&self, py: Python<'_>, on: bool) -> PyResult<()> {
                self.cell.set_enabled(py, on)
            }

            /// The level (0-based) once built; `None` before.
            #[getter]
            fn level(&self) -> PyResult<Option<usize>> {
                self.cell.level()
            }

            fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
                let level = self.cell.level()?;
                self.cell.read(py, |c| format!("{}(rows={}, level={:?})", $name, c.dim(), level))
            }
        }
    };
}

constraint_class!(
    /// Joint position limits from the model: `lower <= q + qdot dt <=
    /// upper`, hard unless `soft`.
    PyJointPositionLimit, "JointPositionLimit", JointPositionLimit, {
    /// The limits of `model`; `soft=weight` for slack limits.
    #[new]
    #[pyo3(signature = (model, *, soft = None))]
    fn new(model: &PyModel, soft: Option<f64>) -> PyResult<Self> {
        let c = opt(JointPositionLimit::from_model(&model.0), soft, |c, w| c.soft(w))?;
        Ok(Self::wrap(c))
    }
});

constraint_class!(
    /// Joint velocity limits `|qdot_i| <= max_i` [rad/s, m/s].
    PyJointVelocityLimit, "JointVelocityLimit", JointVelocityLimit, {
    /// The limits of `model`, or `max` (`nv` entries); `scale` in (0, 1]
    /// scales them.
    #[new]
    #[pyo3(signature = (model = None, *, max = None, scale = None))]
    fn new(model: Option<&PyModel>, max: Option<Vector<'_>>, scale: Option<f64>) -> PyResult<Self> {
        let c = match (model, max) {
            (Some(m), None) => JointVelocityLimit::from_model(&m.0).map_err(errors::model)?,
            (None, Some(max)) => {
                JointVelocityLimit::new(&convert::slice(&max)).map_err(errors::task)?
            }
            _ => {
                return Err(PyTypeError::new_err(
                    "give either a model (its URDF velocity limits) or max=[...] (nv entries)",
                ));
            }
        };
        Ok(Self::wrap(opt(c, scale, |c, s| c.scaled(s))?))
    }
});

constraint_class!(
    /// Joint acceleration limits `|qdot - qdot_prev| <= max dt`
    /// [rad/s^2, m/s^2].
    PyJointAccelerationLimit, "JointAccelerationLimit", JointAccelerationLimit, {
    /// Limits `max` (`nv` entries).
    #[new]
    fn new(max: Vector<'_>) -> PyResult<Self> {
        let c = JointAccelerationLimit::new(&convert::slice(&max)).map_err(errors::task)?;
        Ok(Self::wrap(c))
    }
});

constraint_class!(
    /// Keeps two shapes at least `d_safe` [m] apart (a velocity damper
    /// that acts within `influence`).
    PyDistanceConstraint, "DistanceConstraint", DistanceConstraint, {
    /// Shapes `a` and `b` kept `d_safe` [m] apart.
    #[new]
    #[pyo3(signature = (a, b, d_safe, *, influence = None, gain = None, soft = None))]
    fn new(
        a: PyShape,
        b: PyShape,
        d_safe: f64,
        influence: Option<f64>,
        gain: Option<f64>,
        soft: Option<f64>,
    ) -> PyResult<Self> {
        let c = DistanceConstraint::new(a.0, b.0, d_safe).map_err(errors::task)?;
        let c = opt(c, influence, |c, v| c.with_influence(v))?;
        let c = opt(c, gain, |c, v| c.with_gain(v))?;
        let c = opt(c, soft, |c, v| c.soft(v))?;
        Ok(Self::wrap(c))
    }
});

constraint_class!(
    /// Self-collision and obstacle avoidance over many shapes in a fixed
    /// number of rows (the closest pairs each tick).
    PyCollisionConstraint, "CollisionConstraint", CollisionConstraint, {
    /// The robot's `shapes` against each other (pairs `allowed` skipped)
    /// and against `obstacles`, in `rows` rows keeping `d_safe` [m].
    #[new]
    #[pyo3(signature = (model, shapes, *, obstacles = None, self_collision = true, allowed = None, rows = 16, d_safe = 0.01, detection_distance = None, gain = None, soft = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        model: &PyModel,
        shapes: Vec<PyNamedShape>,
        obstacles: Option<Vec<PyNamedShape>>,
        self_collision: bool,
        allowed: Option<PyAllowedCollisions>,
        rows: usize,
        d_safe: f64,
        detection_distance: Option<f64>,
        gain: Option<f64>,
        soft: Option<f64>,
    ) -> PyResult<Self> {
        let shapes: Vec<_> = shapes.into_iter().map(|s| s.0).collect();
        let obstacles: Vec<_> = obstacles.unwrap_or_default().into_iter().map(|s| s.0).collect();
        let allowed = allowed.unwrap_or_default().0;
        let c = match (self_collision, obstacles.is_empty()) {
            (true, true) => CollisionConstraint::self_collision(&model.0, shapes, &allowed, rows, d_safe),
            (false, _) => CollisionConstraint::obstacles(&model.0, shapes, obstacles, rows, d_safe),
            (true, false) => CollisionConstraint::self_and_obstacles(
                &model.0, shapes, obstacles, &allowed, rows, d_safe,
            ),
        }
        .map_err(errors::task)?;
        let c = opt(c, detection_distance, |c, v| c.with_detection_distance(v))?;
        let c = opt(c, gain, |c, v| c.with_gain(v))?;
        let c = opt(c, soft, |c, v| c.soft(v))?;
        Ok(Self::wrap(c))
    }

    /// The smallest distance [m] the last solve measured (`None` before).
    #[getter]
    fn min_distance(&self, py: Python<'_>) -> PyResult<Option<f64>> {
        self.cell.read(py, |c| c.min_distance())
    }

    /// Pairs checked each tick (after the allowed-collision matrix).
    #[getter]
    fn considered(&self, py: Python<'_>) -> PyResult<usize> {
        self.cell.read(py, |c| c.considered())
    }
});

constraint_class!(
    /// Keeps the shaft's insertion depth past the trocar in `[min, max]`
    /// [m].
    PyInsertionDepthConstraint, "InsertionDepthConstraint", InsertionDepthConstraint, {
    /// `shaft` through `trocar` [m] at a depth in `[min, max]` [m].
    #[new]
    #[pyo3(signature = (shaft, trocar, min, max, *, gain = None, soft = None))]
    fn new(
        shaft: PyShaft,
        trocar: Vector<'_>,
        min: f64,
        max: f64,
        gain: Option<f64>,
        soft: Option<f64>,
    ) -> PyResult<Self> {
        let c = InsertionDepthConstraint::new(shaft.0, convert::vector3(&trocar, "trocar")?, min, max)
            .map_err(errors::task)?;
        let c = opt(c, gain, |c, v| c.with_gain(v))?;
        let c = opt(c, soft, |c, v| c.soft(v))?;
        Ok(Self::wrap(c))
    }
});

constraint_class!(
    /// Keeps a point's projection at least `margin` [px] inside the image.
    PyKeepInViewConstraint, "KeepInViewConstraint", KeepInViewConstraint, {
    /// `point` kept `margin` [px] inside `camera`'s image.
    #[new]
    #[pyo3(signature = (camera, point, margin, *, gain = None, soft = None))]
    fn new(
        camera: PyPinholeCamera,
        point: PyFramePoint,
        margin: f64,
        gain: Option<f64>,
        soft: Option<f64>,
    ) -> PyResult<Self> {
        let c = KeepInViewConstraint::new(camera.0, point.0, margin).map_err(errors::task)?;
        let c = opt(c, gain, |c, v| c.with_gain(v))?;
        let c = opt(c, soft, |c, v| c.soft(v))?;
        Ok(Self::wrap(c))
    }
});

constraint_class!(
    /// Keeps a point's projection inside a dead band about the image centre
    /// (a box of half sizes, or a circle) [px].
    PyImageDeadBandConstraint, "ImageDeadBandConstraint", ImageDeadBandConstraint, {
    /// `point` kept inside a box (`half_width`, `half_height`) or a circle
    /// (`radius`) [px] about `centre` (default the principal point).
    #[new]
    #[pyo3(signature = (camera, point, *, half_width = None, half_height = None, radius = None, centre = None, activation = None, gain = None, soft = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        camera: PyPinholeCamera,
        point: PyFramePoint,
        half_width: Option<f64>,
        half_height: Option<f64>,
        radius: Option<f64>,
        centre: Option<Vector<'_>>,
        activation: Option<f64>,
        gain: Option<f64>,
        soft: Option<f64>,
    ) -> PyResult<Self> {
        let zone = match (half_width, half_height, radius) {
            (Some(w), Some(h), None) => DeadBandZone::Box {
                half_width: w,
                half_height: h,
            },
            (None, None, Some(r)) => DeadBandZone::Circle { radius: r },
            _ => {
                return Err(PyTypeError::new_err(
                    "give half_width and half_height (a box) or radius (a circle) [px]",
                ));
            }
        };
        let c = ImageDeadBandConstraint::new(camera.0, point.0, zone).map_err(errors::task)?;
        let centre = centre.map(|c| convert::pixel(&c, "centre")).transpose()?;
        let c = opt(c, centre, |c, v| c.with_centre(v))?;
        let c = opt(c, activation, |c, v| c.with_activation(v))?;
        let c = opt(c, gain, |c, v| c.with_gain(v))?;
        let c = opt(c, soft, |c, v| c.soft(v))?;
        Ok(Self::wrap(c))
    }
});

class_list!(
    Constraints,
    is_constraint,
    PyJointPositionLimit: JointPositionLimit,
    PyJointVelocityLimit: JointVelocityLimit,
    PyJointAccelerationLimit: JointAccelerationLimit,
    PyDistanceConstraint: DistanceConstraint,
    PyCollisionConstraint: CollisionConstraint,
    PyInsertionDepthConstraint: InsertionDepthConstraint,
    PyKeepInViewConstraint: KeepInViewConstraint,
    PyImageDeadBandConstraint: ImageDeadBandConstraint,
);

//! Every task of `hqp::tasks`. Each Python class holds its Rust task in a
//! [`Cell`]: in the object until it is built into a hierarchy, then in the
//! hierarchy. Gains [1/s] and weights are validated when set.

use hqp::solver::HqpBuilder;
use hqp::tasks::{
    CenterOfMassTask, DistanceTask, FrameOrientationTask, FramePoseTask, FramePositionTask,
    HorizonTask, ImageCentroidTask, ImagePointMotion, ImagePointTask, ImageSpreadTask, ImageTarget,
    InsertionDepthTask, PoseAxes, PostureTask, RcmForm, RcmTask, RelativeFramePoseTask,
    RelativePositionTask, Task, TaskError,
};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::cell::{Cell, HasCell, Tasks, class_list, lock};
use crate::convert::{self, Matrix, Vector};
use crate::model::{PyFrameId, PyKinematicState};
use crate::shapes::{PyFramePoint, PyPinholeCamera, PyShaft, PyShape};

/// Sets the optional `gain` and `weight` of a new task.
fn gains<T>(
    mut t: T,
    gain: Option<f64>,
    weight: Option<f64>,
    set_gain: impl Fn(&mut T, f64) -> Result<(), TaskError>,
    set_weight: impl Fn(&mut T, f64) -> Result<(), TaskError>,
) -> PyResult<T> {
    if let Some(g) = gain {
        set_gain(&mut t, g).map_err(crate::errors::task)?;
    }
    if let Some(w) = weight {
        set_weight(&mut t, w).map_err(crate::errors::task)?;
    }
    Ok(t)
}

/// One Python task class: the struct, its cell, the members every task
/// has (`gain`, `weight`, `enabled`, `level`, `error()`, `error_norm()`)
/// and the class's own members.
macro_rules! task_class {
    ($(#[$doc:meta])* $py:ident, $name:literal, $rust:ty, { $($body:tt)* }) => {
        $(#[$doc])*
        #[pyclass(name = $name, module = "hqp", frozen)]
        pub(crate) struct $py {
            cell: Cell<$rust, Tasks>,
        }

        impl HasCell<$rust, Tasks> for $py {
            fn cell(&self) -> &Cell<$rust, Tasks> {
                &self.cell
            }
        }

        impl $py {
            fn wrap(t: $rust, gain: Option<f64>, weight: Option<f64>) -> PyResult<Self> {
                let t = gains(
                    t,
                    gain,
                    weight,
                    |t, g| t.gains_mut().set_gain(g),
                    |t, w| t.gains_mut().set_weight(w),
                )?;
                Ok(Self { cell: Cell::new(t) })
            }
        }

        #[pymethods]
        impl $py {
            $($body)*

            /// The gain [1/s]: the error decays as `exp(-gain t)`.
            #[getter]
            fn gain(&self, py: Python<'_>) -> PyResult<f64> {
                self.cell.read(py, |t| t.gain())
            }

            #[setter]
            fn set_gain(&self, py: Python<'_>, gain: f64) -> PyResult<()> {
                self.cell.write(py, |t| t.gains_mut().set_gain(gain))
            }

            /// The weight among the tasks of its level.
            #[getter]
            fn weight(&self, py: Python<'_>) -> PyResult<f64> {
                self.cell.read(py, |t| t.weight())
            }

            #[setter]
            fn set_weight(&self, py: Python<'_>, weight: f64) -> PyResult<()> {
                self.cell.write(py, |t| t.gains_mut().set_weight(weight))
            }

            /// Whether the task takes part in solves (switching allocates
            /// nothing and keeps the hierarchy's shape).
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

            /// The error the last solve saw (task units).
            fn error<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
                let e = self
                    .cell
                    .with_solver(py, "error()", |h, handle| h.task_error(handle).map(<[f64]>::to_vec))?;
                Ok(PyArray1::from_vec(py, e))
            }

            /// The norm of the error the last solve saw.
            fn error_norm(&self, py: Python<'_>) -> PyResult<f64> {
                self.cell.with_solver(py, "error_norm()", |h, handle| h.task_error_norm(handle))
            }

            fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
                let level = self.cell.level()?;
                self.cell.read(py, |t| {
                    format!("{}(gain={:?}, weight={:?}, level={:?})", $name, t.gain(), t.weight(), level)
                })
            }
        }
    };
}

fn pose_axes(axes: &str) -> PyResult<PoseAxes> {
    match axes {
        "target" => Ok(PoseAxes::Target),
        "reference" => Ok(PoseAxes::Reference),
        other => Err(PyValueError::new_err(format!(
            "axes must be 'target' or 'reference', not {other:?}"
        ))),
    }
}

/// The pose options every pose task takes.
macro_rules! pose_options {
    ($t:ident, $orientation_gain:ident, $axis_weights:ident, $axes:ident) => {{
        let mut t = $t;
        if let Some(g) = $orientation_gain {
            t.set_orientation_gain(g).map_err(crate::errors::task)?;
        }
        if let Some(w) = $axis_weights {
            t.set_axis_weights(w).map_err(crate::errors::task)?;
        }
        t.with_axes(pose_axes($axes)?)
    }};
}

task_class!(
    /// The pose of a frame: one SE(3) task, `e = log(T_target^-1 T(q))`
    /// (6 rows, `[m]` then `[rad]`). Targets are 4 x 4 homogeneous
    /// transforms in the base frame.
    PyFramePoseTask, "FramePoseTask", FramePoseTask, {
    /// `frame` to `target` (4 x 4). `gain` drives the six rows unless
    /// `orientation_gain` gives the orientation rows their own;
    /// `axis_weights` weigh the rows `[x y z rx ry rz]`; `axes` is
    /// `'target'` or `'reference'`.
    #[new]
    #[pyo3(signature = (frame, target, *, gain = None, weight = None, orientation_gain = None, axis_weights = None, axes = "target"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        frame: PyFrameId,
        target: Matrix<'_>,
        gain: Option<f64>,
        weight: Option<f64>,
        orientation_gain: Option<f64>,
        axis_weights: Option<[f64; 6]>,
        axes: &str,
    ) -> PyResult<Self> {
        let t = FramePoseTask::new(frame.0, convert::pose(&target, "target")?)
            .map_err(crate::errors::task)?;
        let t = pose_options!(t, orientation_gain, axis_weights, axes);
        Self::wrap(t, gain, weight)
    }

    /// The target pose (4 x 4, base frame).
    #[getter]
    fn target<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let t = self.cell.read(py, |t| *t.target())?;
        Ok(convert::pose_to_py(py, &t))
    }

    /// Sets the target pose (4 x 4, base frame).
    fn set_target(&self, py: Python<'_>, target: Matrix<'_>) -> PyResult<()> {
        let pose = convert::pose(&target, "target")?;
        self.cell.write(py, |t| t.set_target(pose))
    }

    /// Sets the target to the frame's pose in `state` (pink's
    /// `set_target_from_configuration`).
    fn set_target_from(&self, py: Python<'_>, state: &PyKinematicState) -> PyResult<()> {
        let s = lock(&state.inner)?;
        self.cell.write(py, |t| t.set_target_from(&s))
    }

    /// The orientation rows' gain [1/s]: their own, or the task's `gain`.
    #[getter]
    fn orientation_gain(&self, py: Python<'_>) -> PyResult<f64> {
        self.cell.read(py, |t| t.orientation_gain())
    }

    #[setter]
    fn set_orientation_gain(&self, py: Python<'_>, g: f64) -> PyResult<()> {
        self.cell.write(py, |t| t.set_orientation_gain(g))
    }

    /// The weights of rows `[x y z rx ry rz]`.
    #[getter]
    fn axis_weights(&self, py: Python<'_>) -> PyResult<[f64; 6]> {
        self.cell.read(py, |t| *t.axis_weights())
    }
});

task_class!(
    /// The pose of frame `a` in frame `b`: `e = log(T_target^-1 T_ba(q))`.
    PyRelativeFramePoseTask, "RelativeFramePoseTask", RelativeFramePoseTask, {
    /// Frame `a` to `target_in_b` (4 x 4, `b_from_a`); options as
    /// `FramePoseTask`.
    #[new]
    #[pyo3(signature = (a, b, target_in_b, *, gain = None, weight = None, orientation_gain = None, axis_weights = None, axes = "target"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        a: PyFrameId,
        b: PyFrameId,
        target_in_b: Matrix<'_>,
        gain: Option<f64>,
        weight: Option<f64>,
        orientation_gain: Option<f64>,
        axis_weights: Option<[f64; 6]>,
        axes: &str,
    ) -> PyResult<Self> {
        let t = RelativeFramePoseTask::new(a.0, b.0, convert::pose(&target_in_b, "target_in_b")?)
            .map_err(crate::errors::task)?;
        let t = pose_options!(t, orientation_gain, axis_weights, axes);
        Self::wrap(t, gain, weight)
    }

    /// The target (4 x 4, `b_from_a`).
    #[getter]
    fn target<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let t = self.cell.read(py, |t| *t.target())?;
        Ok(convert::pose_to_py(py, &t))
    }

    /// Sets the target (4 x 4, `b_from_a`).
    fn set_target(&self, py: Python<'_>, target_in_b: Matrix<'_>) -> PyResult<()> {
        let pose = convert::pose(&target_in_b, "target_in_b")?;
        self.cell.write(py, |t| t.set_target(pose))
    }

    /// Sets the target to the relative pose in `state`.
    fn set_target_from(&self, py: Python<'_>, state: &PyKinematicState) -> PyResult<()> {
        let s = lock(&state.inner)?;
        self.cell.write(py, |t| t.set_target_from(&s))
    }
});

task_class!(
    /// The position of a point on a frame, base frame (3 rows, [m]).
    PyFramePositionTask, "FramePositionTask", FramePositionTask, {
    /// `point` [m] (default the origin) of `frame` to `target` [m].
    #[new]
    #[pyo3(signature = (frame, target, *, point = None, gain = None, weight = None))]
    fn new(
        frame: PyFrameId,
        target: Vector<'_>,
        point: Option<Vector<'_>>,
        gain: Option<f64>,
        weight: Option<f64>,
    ) -> PyResult<Self> {
        let mut t = FramePositionTask::new(frame.0, convert::vector3(&target, "target")?)
            .map_err(crate::errors::task)?;
        if let Some(p) = point {
            t = t
                .with_point(convert::vector3(&p, "point")?)
                .map_err(crate::errors::task)?;
        }
        Self::wrap(t, gain, weight)
    }

    /// The target [m], base frame.
    #[getter]
    fn target<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let t = self.cell.read(py, |t| *t.target())?;
        Ok(convert::vector3_to_py(py, &t))
    }

    /// Sets the target [m], base frame.
    fn set_target(&self, py: Python<'_>, target: Vector<'_>) -> PyResult<()> {
        let v = convert::vector3(&target, "target")?;
        self.cell.write(py, |t| t.set_target(v))
    }

    /// Sets the target to the point's position in `state`.
    fn set_target_from(&self, py: Python<'_>, state: &PyKinematicState) -> PyResult<()> {
        let s = lock(&state.inner)?;
        self.cell.write(py, |t| t.set_target_from(&s))
    }
});

task_class!(
    /// The orientation of a frame (3 rows, the rotation vector [rad]).
    PyFrameOrientationTask, "FrameOrientationTask", FrameOrientationTask, {
    /// `frame` to the rotation `target` (3 x 3, base frame).
    #[new]
    #[pyo3(signature = (frame, target, *, gain = None, weight = None))]
    fn new(
        frame: PyFrameId,
        target: Matrix<'_>,
        gain: Option<f64>,
        weight: Option<f64>,
    ) -> PyResult<Self> {
        let t = FrameOrientationTask::new(frame.0, convert::rotation(&target, "target")?)
            .map_err(crate::errors::task)?;
        Self::wrap(t, gain, weight)
    }

    /// The target rotation (3 x 3).
    #[getter]
    fn target<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let t = self.cell.read(py, |t| *t.target())?;
        Ok(convert::rotation_to_py(py, &t))
    }

    /// Sets the target rotation (3 x 3).
    fn set_target(&self, py: Python<'_>, target: Matrix<'_>) -> PyResult<()> {
        let r = convert::rotation(&target, "target")?;
        self.cell.write(py, |t| t.set_target(r))
    }

    /// Sets the target to the frame's orientation in `state`.
    fn set_target_from(&self, py: Python<'_>, state: &PyKinematicState) -> PyResult<()> {
        let s = lock(&state.inner)?;
        self.cell.write(py, |t| t.set_target_from(&s))
    }
});

task_class!(
    /// A reference configuration (`nv` rows, `q (-) target`): what the
    /// redundancy is left for.
    PyPostureTask, "PostureTask", PostureTask, {
    /// The posture `target` (`nq` entries).
    #[new]
    #[pyo3(signature = (target, *, gain = None, weight = None))]
    fn new(target: Vector<'_>, gain: Option<f64>, weight: Option<f64>) -> PyResult<Self> {
        let t = PostureTask::new(&convert::slice(&target)).map_err(crate::errors::task)?;
        Self::wrap(t, gain, weight)
    }

    /// The target configuration (`nq`).
    #[getter]
    fn target<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let t = self.cell.read(py, |t| t.target().to_vec())?;
        Ok(PyArray1::from_vec(py, t))
    }

    /// Sets the target configuration (`nq`).
    fn set_target(&self, py: Python<'_>, target: Vector<'_>) -> PyResult<()> {
        let q = convert::slice(&target);
        self.cell.write(py, |t| t.set_target(&q))
    }

    /// Sets the target to the configuration of `state`.
    fn set_target_from(&self, py: Python<'_>, state: &PyKinematicState) -> PyResult<()> {
        let s = lock(&state.inner)?;
        self.cell.write(py, |t| t.set_target_from(&s))
    }
});

task_class!(
    /// The position of frame `a`'s origin in frame `b` (3 rows, [m]).
    PyRelativePositionTask, "RelativePositionTask", RelativePositionTask, {
    /// `a`'s origin to `target_in_b` [m], in `b`.
    #[new]
    #[pyo3(signature = (a, b, target_in_b, *, gain = None, weight = None))]
    fn new(
        a: PyFrameId,
        b: PyFrameId,
        target_in_b: Vector<'_>,
        gain: Option<f64>,
        weight: Option<f64>,
    ) -> PyResult<Self> {
        let v = convert::vector3(&target_in_b, "target_in_b")?;
        let t = RelativePositionTask::new(a.0, b.0, v).map_err(crate::errors::task)?;
        Self::wrap(t, gain, weight)
    }

    /// Sets the target [m], in `b`.
    fn set_target(&self, py: Python<'_>, target_in_b: Vector<'_>) -> PyResult<()> {
        let v = convert::vector3(&target_in_b, "target_in_b")?;
        self.cell.write(py, |t| t.set_target(v))
    }
});

task_class!(
    /// The whole robot's centre of mass, base frame (mass-weighted over the
    /// URDF inertials; 3 rows [m], or the axes chosen).
    PyCenterOfMassTask, "CenterOfMassTask", CenterOfMassTask, {
    /// The centre of mass to `target` [m]. `axes`: which of x, y, z are
    /// rows (`horizontal=True` is `(True, True, False)`).
    #[new]
    #[pyo3(signature = (target, *, axes = None, horizontal = false, gain = None, weight = None))]
    fn new(
        target: Vector<'_>,
        axes: Option<[bool; 3]>,
        horizontal: bool,
        gain: Option<f64>,
        weight: Option<f64>,
    ) -> PyResult<Self> {
        let v = convert::vector3(&target, "target")?;
        let mut t = if horizontal {
            CenterOfMassTask::horizontal(v)
        } else {
            CenterOfMassTask::new(v)
        }
        .map_err(crate::errors::task)?;
        if let Some(a) = axes {
            t = t.with_axes(a).map_err(crate::errors::task)?;
        }
        Self::wrap(t, gain, weight)
    }

    /// The target [m], base frame.
    #[getter]
    fn target<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let t = self.cell.read(py, |t| *t.target())?;
        Ok(convert::vector3_to_py(py, &t))
    }

    /// Sets the target [m], base frame.
    fn set_target(&self, py: Python<'_>, target: Vector<'_>) -> PyResult<()> {
        let v = convert::vector3(&target, "target")?;
        self.cell.write(py, |t| t.set_target(v))
    }

    /// Sets the target to the centre of mass in `state`.
    fn set_target_from(&self, py: Python<'_>, state: &PyKinematicState) -> PyResult<()> {
        let s = lock(&state.inner)?;
        self.cell.write(py, |t| t.set_target_from(&s))
    }
});

task_class!(
    /// The signed distance between two shapes (1 row, [m]).
    PyDistanceTask, "DistanceTask", DistanceTask, {
    /// Shapes `a` and `b` to `target` [m] apart.
    #[new]
    #[pyo3(signature = (a, b, target, *, gain = None, weight = None))]
    fn new(a: PyShape, b: PyShape, target: f64, gain: Option<f64>, weight: Option<f64>) -> PyResult<Self> {
        let t = DistanceTask::new(a.0, b.0, target).map_err(crate::errors::task)?;
        Self::wrap(t, gain, weight)
    }

    /// The target distance [m].
    #[getter]
    fn target(&self, py: Python<'_>) -> PyResult<f64> {
        self.cell.read(py, |t| t.target())
    }

    /// Sets the target distance [m].
    fn set_target(&self, py: Python<'_>, target: f64) -> PyResult<()> {
        self.cell.write(py, |t| t.set_target(target))
    }
});

task_class!(
    /// Remote centre of motion: the shaft passes through the trocar point
    /// (the seed paper's level 1).
    PyRcmTask, "RcmTask", RcmTask, {
    /// `shaft` through `trocar` [m], base frame. `form`: `'scalar'` (the
    /// paper's, 1 row), `'orthogonal'` (2 rows) or `'full'` (3 rows);
    /// `step_correction` adds the second-order correction.
    #[new]
    #[pyo3(signature = (shaft, trocar, *, form = "scalar", step_correction = false, gain = None, weight = None))]
    fn new(
        shaft: PyShaft,
        trocar: Vector<'_>,
        form: &str,
        step_correction: bool,
        gain: Option<f64>,
        weight: Option<f64>,
    ) -> PyResult<Self> {
        let form = match form {
            "scalar" => RcmForm::Scalar,
            "orthogonal" => RcmForm::Orthogonal,
            "full" => RcmForm::Full,
            other => {
                return Err(PyValueError::new_err(format!(
                    "form must be 'scalar', 'orthogonal' or 'full', not {other:?}"
                )));
            }
        };
        let mut t = RcmTask::new(shaft.0, convert::vector3(&trocar, "trocar")?, form)
            .map_err(crate::errors::task)?;
        if step_correction {
            t = t.with_step_correction();
        }
        Self::wrap(t, gain, weight)
    }

    /// Moves the trocar [m], base frame.
    fn set_trocar(&self, py: Python<'_>, trocar: Vector<'_>) -> PyResult<()> {
        let v = convert::vector3(&trocar, "trocar")?;
        self.cell.write(py, |t| t.set_trocar(v))
    }

    /// The distance [m] from the trocar to the shaft's line in `state`.
    fn rcm_error(&self, py: Python<'_>, state: &PyKinematicState) -> PyResult<f64> {
        let s = lock(&state.inner)?;
        self.cell.read(py, |t| t.rcm_error(&s))?.map_err(crate::errors::task)
    }
});

task_class!(
    /// How deep the shaft's tip is past the trocar, along the shaft (1
    /// row, [m]).
    PyInsertionDepthTask, "InsertionDepthTask", InsertionDepthTask, {
    /// `shaft` through `trocar` [m] at depth `target` [m].
    #[new]
    #[pyo3(signature = (shaft, trocar, target, *, gain = None, weight = None))]
    fn new(
        shaft: PyShaft,
        trocar: Vector<'_>,
        target: f64,
        gain: Option<f64>,
        weight: Option<f64>,
    ) -> PyResult<Self> {
        let t = InsertionDepthTask::new(shaft.0, convert::vector3(&trocar, "trocar")?, target)
            .map_err(crate::errors::task)?;
        Self::wrap(t, gain, weight)
    }
});

/// A world point [m] (base frame) or a measured pixel at a depth [m].
fn image_target(
    world: Option<Vector<'_>>,
    pixel: Option<Vector<'_>>,
    depth: Option<f64>,
) -> PyResult<ImageTarget> {
    match (world, pixel, depth) {
        (Some(w), None, None) => Ok(ImageTarget::World(convert::vector3(&w, "world")?)),
        (None, Some(p), Some(d)) => Ok(ImageTarget::Measured {
            pixel: convert::pixel(&p, "pixel")?,
            depth: d,
        }),
        _ => Err(PyTypeError::new_err(
            "give either world=[x, y, z] (base frame, m) or pixel=[u, v] with depth (m)",
        )),
    }
}

fn point_motion(tracked: bool) -> ImagePointMotion {
    if tracked {
        ImagePointMotion::Tracked
    } else {
        ImagePointMotion::Static
    }
}

task_class!(
    /// Image-based visual servoing of one point (2 rows, [px]): its
    /// projection goes to `desired` (default the principal point).
    PyImagePointTask, "ImagePointTask", ImagePointTask, {
    /// The point `world` [m] (base frame), or a `pixel` measured at
    /// `depth` [m], seen by `camera`.
    #[new]
    #[pyo3(signature = (camera, *, world = None, pixel = None, depth = None, desired = None, gain = None, weight = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        camera: PyPinholeCamera,
        world: Option<Vector<'_>>,
        pixel: Option<Vector<'_>>,
        depth: Option<f64>,
        desired: Option<Vector<'_>>,
        gain: Option<f64>,
        weight: Option<f64>,
    ) -> PyResult<Self> {
        let target = image_target(world, pixel, depth)?;
        let mut t = ImagePointTask::new(camera.0, target).map_err(crate::errors::task)?;
        if let Some(d) = desired {
            t = t
                .with_desired(convert::pixel(&d, "desired")?)
                .map_err(crate::errors::task)?;
        }
        Self::wrap(t, gain, weight)
    }

    /// Sets the point: `world` [m], or `pixel` at `depth` [m].
    #[pyo3(signature = (*, world = None, pixel = None, depth = None))]
    fn set_target(
        &self,
        py: Python<'_>,
        world: Option<Vector<'_>>,
        pixel: Option<Vector<'_>>,
        depth: Option<f64>,
    ) -> PyResult<()> {
        let target = image_target(world, pixel, depth)?;
        self.cell.write(py, |t| t.set_target(target))
    }

    /// The distance [px] from the point's projection to the desired pixel
    /// in `state`.
    fn pixel_error(&self, py: Python<'_>, state: &PyKinematicState) -> PyResult<f64> {
        let s = lock(&state.inner)?;
        self.cell.read(py, |t| t.pixel_error(&s))?.map_err(crate::errors::task)
    }
});

task_class!(
    /// The centroid of several points' projections (2 rows, [px]).
    PyImageCentroidTask, "ImageCentroidTask", ImageCentroidTask, {
    /// The centroid of `points` seen by `camera` to `desired` [px]
    /// (default the principal point); `tracked=False` for points fixed in
    /// the world.
    #[new]
    #[pyo3(signature = (camera, points, *, desired = None, tracked = true, gain = None, weight = None))]
    fn new(
        camera: PyPinholeCamera,
        points: Vec<PyFramePoint>,
        desired: Option<Vector<'_>>,
        tracked: bool,
        gain: Option<f64>,
        weight: Option<f64>,
    ) -> PyResult<Self> {
        let pts: Vec<_> = points.iter().map(|p| p.0).collect();
        let mut t = ImageCentroidTask::new(camera.0, &pts)
            .map_err(crate::errors::task)?
            .with_point_motion(point_motion(tracked));
        if let Some(d) = desired {
            t = t
                .with_desired(convert::pixel(&d, "desired")?)
                .map_err(crate::errors::task)?;
        }
        Self::wrap(t, gain, weight)
    }
});

task_class!(
    /// How spread several points' projections are, as a fraction of the
    /// image (1 row): a zoom by insertion.
    PyImageSpreadTask, "ImageSpreadTask", ImageSpreadTask, {
    /// `points` seen by `camera` to spread over `fraction` (0, 1] of the
    /// image.
    #[new]
    #[pyo3(signature = (camera, points, fraction, *, tracked = true, gain = None, weight = None))]
    fn new(
        camera: PyPinholeCamera,
        points: Vec<PyFramePoint>,
        fraction: f64,
        tracked: bool,
        gain: Option<f64>,
        weight: Option<f64>,
    ) -> PyResult<Self> {
        let pts: Vec<_> = points.iter().map(|p| p.0).collect();
        let t = ImageSpreadTask::new(camera.0, &pts, fraction)
            .map_err(crate::errors::task)?
            .with_point_motion(point_motion(tracked));
        Self::wrap(t, gain, weight)
    }
});

task_class!(
    /// A level view: the camera's roll about its optical axis against a
    /// `reference` direction (1 row, [rad]).
    PyHorizonTask, "HorizonTask", HorizonTask, {
    /// `camera` kept level against `reference` (base frame, e.g. up);
    /// `roll_target` [rad], `singular_angle` [rad] below which the roll is
    /// undefined.
    #[new]
    #[pyo3(signature = (camera, reference, *, roll_target = None, singular_angle = None, gain = None, weight = None))]
    fn new(
        camera: PyPinholeCamera,
        reference: Vector<'_>,
        roll_target: Option<f64>,
        singular_angle: Option<f64>,
        gain: Option<f64>,
        weight: Option<f64>,
    ) -> PyResult<Self> {
        let mut t = HorizonTask::new(camera.0, convert::vector3(&reference, "reference")?)
            .map_err(crate::errors::task)?;
        if let Some(r) = roll_target {
            t = t.with_roll_target(r).map_err(crate::errors::task)?;
        }
        if let Some(a) = singular_angle {
            t = t.with_singular_angle(a).map_err(crate::errors::task)?;
        }
        Self::wrap(t, gain, weight)
    }
});

class_list!(
    Tasks,
    is_task,
    PyFramePoseTask: FramePoseTask,
    PyRelativeFramePoseTask: RelativeFramePoseTask,
    PyFramePositionTask: FramePositionTask,
    PyFrameOrientationTask: FrameOrientationTask,
    PyPostureTask: PostureTask,
    PyRelativePositionTask: RelativePositionTask,
    PyCenterOfMassTask: CenterOfMassTask,
    PyDistanceTask: DistanceTask,
    PyRcmTask: RcmTask,
    PyInsertionDepthTask: InsertionDepthTask,
    PyImagePointTask: ImagePointTask,
    PyImageCentroidTask: ImageCentroidTask,
    PyImageSpreadTask: ImageSpreadTask,
    PyHorizonTask: HorizonTask,
);

//! `Model`, `FrameId` and `KinematicState`.

use std::sync::{Arc, Mutex};

use hqp::model::{
    FrameId, JacobianFrame, KinematicState, MimicJoints, Model, RootJoint, UrdfOptions,
};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::cell::lock;
use crate::convert::{self, Matrix, Vector};
use crate::errors;

/// A frame of a model (a link, or a frame attached in code). Get one with
/// `Model.frame_id(name)`; it is only valid with the model that gave it.
#[pyclass(name = "FrameId", module = "hqp", frozen, eq, hash, from_py_object)]
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) struct PyFrameId(pub(crate) FrameId);

#[pymethods]
impl PyFrameId {
    /// The frame's index in its model.
    #[getter]
    fn index(&self) -> usize {
        self.0.index()
    }

    fn __repr__(&self) -> String {
        format!("FrameId({})", self.0.index())
    }
}

/// A kinematic tree loaded from URDF, in Pinocchio's joint order.
///
/// `q` has `nq` entries and velocities `nv` (they differ for a free flyer
/// and for continuous joints); units are SI (m, rad, s).
#[pyclass(name = "Model", module = "hqp", frozen)]
pub(crate) struct PyModel(pub(crate) Arc<Model>);

fn options(
    root_joint: &str,
    mimic: &str,
    base: Option<&str>,
    tip: Option<&str>,
) -> PyResult<UrdfOptions> {
    let root = match root_joint {
        "fixed" => RootJoint::Fixed,
        "free_flyer" | "free-flyer" => RootJoint::FreeFlyer,
        "planar" => RootJoint::Planar,
        other => {
            return Err(PyValueError::new_err(format!(
                "root_joint must be 'fixed', 'free_flyer' or 'planar', not {other:?}"
            )));
        }
    };
    let mimic = match mimic {
        "follow" => MimicJoints::Follow,
        "independent" => MimicJoints::Independent,
        other => {
            return Err(PyValueError::new_err(format!(
                "mimic must be 'follow' or 'independent', not {other:?}"
            )));
        }
    };
    let mut o = UrdfOptions::new().with_root_joint(root).with_mimic(mimic);
    if let Some(b) = base {
        o = o.with_base(b);
    }
    if let Some(t) = tip {
        o = o.with_tip(t);
    }
    Ok(o)
}

impl PyModel {
    pub(crate) fn frame_of(&self, frame: &Bound<'_, PyAny>) -> PyResult<FrameId> {
        frame_arg(&self.0, frame)
    }
}

/// `frame` as a frame of `model`: a `FrameId` or a frame name.
pub(crate) fn frame_arg(model: &Model, frame: &Bound<'_, PyAny>) -> PyResult<FrameId> {
    if let Ok(id) = frame.extract::<PyFrameId>() {
        model.frame_name(id.0).map_err(errors::model)?;
        Ok(id.0)
    } else if let Ok(name) = frame.extract::<String>() {
        model.frame_id(&name).map_err(errors::model)
    } else {
        Err(PyTypeError::new_err(
            "a frame is a FrameId or a frame name (str)",
        ))
    }
}

#[pymethods]
impl PyModel {
    /// Loads a URDF file. `root_joint`: `'fixed'`, `'free_flyer'` or
    /// `'planar'`; `mimic`: `'follow'` or `'independent'`; `base` and
    /// `tip`: a sub-model (the chain from `base` to `tip`).
    #[staticmethod]
    #[pyo3(signature = (path, *, root_joint = "fixed", mimic = "follow", base = None, tip = None))]
    fn from_urdf_file(
        path: std::path::PathBuf,
        root_joint: &str,
        mimic: &str,
        base: Option<&str>,
        tip: Option<&str>,
    ) -> PyResult<Self> {
        let o = options(root_joint, mimic, base, tip)?;
        Model::from_urdf_file_with_options(path, &o)
            .map(|m| Self(Arc::new(m)))
            .map_err(errors::model)
    }

    /// Loads a URDF from its XML text (options as `from_urdf_file`).
    #[staticmethod]
    #[pyo3(signature = (xml, *, root_joint = "fixed", mimic = "follow", base = None, tip = None))]
    fn from_urdf_string(
        xml: &str,
        root_joint: &str,
        mimic: &str,
        base: Option<&str>,
        tip: Option<&str>,
    ) -> PyResult<Self> {
        let o = options(root_joint, mimic, base, tip)?;
        Model::from_urdf_str_with_options(xml, &o)
            .map(|m| Self(Arc::new(m)))
            .map_err(errors::model)
    }

    /// The robot's name.
    #[getter]
    fn name(&self) -> &str {
        self.0.name()
    }

    /// Configuration size.
    #[getter]
    fn nq(&self) -> usize {
        self.0.nq()
    }

    /// Velocity size (degrees of freedom).
    #[getter]
    fn nv(&self) -> usize {
        self.0.nv()
    }

    /// The joints' names, in order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.0.joint_names().map(str::to_owned).collect()
    }

    /// The frames' names, by index.
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        self.0.frame_names().map(str::to_owned).collect()
    }

    /// What the URDF reader noticed and tolerated, one line each.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.0.warnings().iter().map(|w| w.to_string()).collect()
    }

    /// Lower position limit of each entry of `v` (`nv`) [rad, m]; `-inf`
    /// for free-flyer, planar and continuous entries.
    #[getter]
    fn lower_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.0.lower_limits())
    }

    /// Upper position limit of each entry of `v` (`nv`) [rad, m].
    #[getter]
    fn upper_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.0.upper_limits())
    }

    /// For each entry of `v`, the entry of `q` it moves one to one, or
    /// `None` (free-flyer and planar entries).
    #[getter]
    fn q_index_of_v(&self) -> Vec<Option<usize>> {
        self.0.q_index_of_v()
    }

    /// Velocity limits (`nv`) [rad/s, m/s]; `inf` where unlimited.
    #[getter]
    fn velocity_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.0.velocity_limits())
    }

    /// Total mass of the links' inertials [kg].
    #[getter]
    fn total_mass(&self) -> f64 {
        self.0.total_mass()
    }

    /// The base frame (the root link).
    #[getter]
    fn base(&self) -> PyFrameId {
        PyFrameId(self.0.base())
    }

    /// The neutral configuration (`nq`: zeros, identity quaternions).
    fn neutral<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.0.neutral())
    }

    /// The frame called `name`.
    fn frame_id(&self, name: &str) -> PyResult<PyFrameId> {
        self.0.frame_id(name).map(PyFrameId).map_err(errors::model)
    }

    /// The name of `frame`.
    fn frame_name(&self, frame: &Bound<'_, PyAny>) -> PyResult<String> {
        let f = self.frame_of(frame)?;
        self.0
            .frame_name(f)
            .map(str::to_owned)
            .map_err(errors::model)
    }

    /// A copy of this model with a frame `name` fixed on `parent` at
    /// `parent_from_frame` (4 x 4, [m]): a tool tip, a camera. The copy's
    /// frames keep their ids; states and hierarchies of this model do not
    /// accept the copy.
    fn with_frame(
        &self,
        name: &str,
        parent: &Bound<'_, PyAny>,
        parent_from_frame: Matrix<'_>,
    ) -> PyResult<(Self, PyFrameId)> {
        let parent = self.frame_of(parent)?;
        let pose = convert::pose(&parent_from_frame, "parent_from_frame")?;
        let mut m = (*self.0).clone();
        let id = m.attach_frame(name, parent, pose).map_err(errors::model)?;
        Ok((Self(Arc::new(m)), PyFrameId(id)))
    }

    /// `q (+) v dt`: the configuration reached from `q` at velocity `v`
    /// [rad/s, m/s] after `dt` [s], on the configuration manifold.
    fn integrate<'py>(
        &self,
        py: Python<'py>,
        q: Vector<'py>,
        v: Vector<'py>,
        dt: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        convert::new_vector(py, self.0.nq(), |o| {
            self.0
                .integrate(&convert::slice(&q), &convert::slice(&v), dt, o)
                .map_err(errors::model)
        })
    }

    /// As `integrate`, into `out` (a float64 array of `nq` entries, not
    /// `q` or `v` itself); allocates nothing.
    fn integrate_into(
        &self,
        q: Vector<'_>,
        v: Vector<'_>,
        dt: f64,
        out: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let out = convert::out_array(out)?;
        if convert::aliases(&q, &out) || convert::aliases(&v, &out) {
            return Err(PyValueError::new_err(
                "out must be another array than q and v",
            ));
        }
        convert::write_out(&out, |o| {
            self.0
                .integrate(&convert::slice(&q), &convert::slice(&v), dt, o)
                .map_err(errors::model)
        })
    }

    /// `q1 (-) q0`: the velocity (`nv`) that takes `q0` to `q1` in 1 s.
    fn difference<'py>(
        &self,
        py: Python<'py>,
        q0: Vector<'py>,
        q1: Vector<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let mut out = vec![0.0; self.0.nv()];
        self.0
            .difference(&convert::slice(&q0), &convert::slice(&q1), &mut out)
            .map_err(errors::model)?;
        Ok(PyArray1::from_vec(py, out))
    }

    /// Raises `ModelError` unless `q` is a valid configuration (length,
    /// finite, limits, unit quaternions).
    fn check_configuration(&self, q: Vector<'_>) -> PyResult<()> {
        self.0
            .check_configuration(&convert::slice(&q))
            .map_err(errors::model)
    }

    /// `q` with every joint clamped into its position limits.
    fn clamp_to_limits<'py>(&self, py: Python<'py>, q: Vector<'py>) -> Bound<'py, PyArray1<f64>> {
        let mut q = convert::slice(&q).into_owned();
        self.0.clamp_to_limits(&mut q);
        PyArray1::from_vec(py, q)
    }

    fn __repr__(&self) -> String {
        format!(
            "Model({:?}, nq={}, nv={})",
            self.0.name(),
            self.0.nq(),
            self.0.nv()
        )
    }
}

/// Forward kinematics of one model at one configuration: frame poses and
/// Jacobians (`6 x nv`, linear rows first), the centre of mass. `update(q)`
/// allocates nothing.
#[pyclass(name = "KinematicState", module = "hqp", frozen)]
pub(crate) struct PyKinematicState {
    pub(crate) model: Arc<Model>,
    pub(crate) inner: Mutex<KinematicState>,
}

impl PyKinematicState {
    fn frame(&self, frame: &Bound<'_, PyAny>) -> PyResult<FrameId> {
        frame_arg(&self.model, frame)
    }
}

fn jacobian_axes(axes: &str) -> PyResult<JacobianFrame> {
    match axes {
        "world" => Ok(JacobianFrame::WorldAligned),
        "local" => Ok(JacobianFrame::Local),
        other => Err(PyValueError::new_err(format!(
            "axes must be 'world' (the base frame's axes at the frame's origin) or 'local', not {other:?}"
        ))),
    }
}

#[pymethods]
impl PyKinematicState {
    /// The state of `model` at its neutral configuration.
    #[new]
    fn new(model: &PyModel) -> Self {
        let mut state = KinematicState::new(model.0.clone());
        // The neutral configuration is always valid.
        let _ = state.update(&model.0.neutral());
        Self {
            model: model.0.clone(),
            inner: Mutex::new(state),
        }
    }

    /// The model.
    #[getter]
    fn model(&self) -> PyModel {
        PyModel(self.model.clone())
    }

    /// The configuration of the last `update` (`nq`).
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(PyArray1::from_slice(py, lock(&self.inner)?.q()))
    }

    /// Computes every frame's pose at `q` (`nq` entries). No allocation.
    fn update(&self, q: Vector<'_>) -> PyResult<()> {
        let q = convert::slice(&q);
        lock(&self.inner)?.update(&q).map_err(errors::model)
    }

    /// The pose of `frame` in the base frame: a 4 x 4 homogeneous
    /// transform (`base_from_frame`, [m]).
    fn frame_pose<'py>(
        &self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.frame(frame)?;
        let s = lock(&self.inner)?;
        let pose = s.frame_pose(f).map_err(errors::model)?;
        Ok(convert::pose_to_py(py, pose))
    }

    /// The pose of frame `a` in frame `b` (`b_from_a`), 4 x 4.
    fn relative_pose<'py>(
        &self,
        py: Python<'py>,
        a: &Bound<'py, PyAny>,
        b: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (a, b) = (self.frame(a)?, self.frame(b)?);
        let pose = lock(&self.inner)?
            .relative_pose(a, b)
            .map_err(errors::model)?;
        Ok(convert::pose_to_py(py, &pose))
    }

    /// The position [m] in the base frame of `point` [m], given in
    /// `frame`.
    fn point_position<'py>(
        &self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
        point: Vector<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let f = self.frame(frame)?;
        let p = convert::vector3(&point, "point")?;
        let x = lock(&self.inner)?
            .point_position(f, &p)
            .map_err(errors::model)?;
        Ok(convert::vector3_to_py(py, &x))
    }

    /// The Jacobian of `frame` (`6 x nv`, linear rows first: `[v; w]` =
    /// `J qdot`). `axes='world'`: in the base frame's axes at the frame's
    /// origin (Pinocchio's `LOCAL_WORLD_ALIGNED`); `'local'`: in the
    /// frame's own axes (`LOCAL`).
    #[pyo3(signature = (frame, axes = "world"))]
    fn frame_jacobian<'py>(
        &self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
        axes: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.frame(frame)?;
        let axes = jacobian_axes(axes)?;
        let mut j = hqp::faer::Mat::<f64>::zeros(6, self.model.nv());
        lock(&self.inner)?
            .frame_jacobian_into(f, axes, j.as_mut())
            .map_err(errors::model)?;
        Ok(convert::matrix_to_py(py, 6, self.model.nv(), |r, c| {
            j[(r, c)]
        }))
    }

    /// The Jacobian (`3 x nv`) of the base-frame velocity of `point` [m],
    /// given in `frame`.
    fn point_jacobian<'py>(
        &self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
        point: Vector<'py>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.frame(frame)?;
        let p = convert::vector3(&point, "point")?;
        let mut j = hqp::faer::Mat::<f64>::zeros(3, self.model.nv());
        lock(&self.inner)?
            .point_jacobian_into(f, &p, j.as_mut())
            .map_err(errors::model)?;
        Ok(convert::matrix_to_py(py, 3, self.model.nv(), |r, c| {
            j[(r, c)]
        }))
    }

    /// The whole robot's centre of mass [m], base frame.
    fn center_of_mass<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let c = lock(&self.inner)?.center_of_mass().map_err(errors::model)?;
        Ok(convert::vector3_to_py(py, &c))
    }

    /// The centre of mass's Jacobian (`3 x nv`), base frame (Pinocchio's
    /// `jacobianCenterOfMass`).
    fn center_of_mass_jacobian<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let mut j = hqp::faer::Mat::<f64>::zeros(3, self.model.nv());
        lock(&self.inner)?
            .center_of_mass_jacobian_into(j.as_mut())
            .map_err(errors::model)?;
        Ok(convert::matrix_to_py(py, 3, self.model.nv(), |r, c| {
            j[(r, c)]
        }))
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyFrameId>()?;
    m.add_class::<PyModel>()?;
    m.add_class::<PyKinematicState>()?;
    Ok(())
}

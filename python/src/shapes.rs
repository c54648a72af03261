//! Points on frames, shapes, shafts and cameras: the values tasks and
//! constraints are made of.

use hqp::geometry::{AllowedCollisions, MeshPaths, NamedShape, Shape, collision_shapes};
use hqp::tasks::{FramePoint, PinholeCamera, Shaft};
use nalgebra::{Isometry3, Vector3};
use pyo3::prelude::*;

use crate::convert::{self, Matrix, Vector};
use crate::errors;
use crate::model::{PyFrameId, PyModel};

/// A point fixed in a frame: `point` [m] in `frame`'s axes.
#[pyclass(name = "FramePoint", module = "hqp", frozen, from_py_object)]
#[derive(Clone, Copy)]
pub(crate) struct PyFramePoint(pub(crate) FramePoint);

#[pymethods]
impl PyFramePoint {
    /// `point` [m] (default: the origin) in `frame`.
    #[new]
    #[pyo3(signature = (frame, point = None))]
    fn new(frame: PyFrameId, point: Option<Vector<'_>>) -> PyResult<Self> {
        let p = match point {
            Some(p) => convert::vector3(&p, "point")?,
            None => Vector3::zeros(),
        };
        Ok(Self(FramePoint::new(frame.0, p)))
    }

    /// The frame.
    #[getter]
    fn frame(&self) -> PyFrameId {
        PyFrameId(self.0.frame)
    }

    /// The point in the frame [m].
    #[getter]
    fn point<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        convert::vector3_to_py(py, &self.0.point)
    }

    fn __repr__(&self) -> String {
        let p = self.0.point;
        format!(
            "FramePoint(FrameId({}), [{}, {}, {}])",
            self.0.frame.index(),
            p.x,
            p.y,
            p.z
        )
    }
}

fn origin(o: Option<Matrix<'_>>) -> PyResult<Isometry3<f64>> {
    match o {
        Some(m) => convert::pose(&m, "origin"),
        None => Ok(Isometry3::identity()),
    }
}

/// A shape fixed on a model frame, for distances, distance constraints and
/// collision avoidance. Make one with the static constructors; sizes in
/// [m], `origin` a 4 x 4 pose in the frame.
#[pyclass(name = "Shape", module = "hqp", frozen, from_py_object)]
#[derive(Clone)]
pub(crate) struct PyShape(pub(crate) Shape);

#[pymethods]
impl PyShape {
    /// A point.
    #[staticmethod]
    fn point(p: PyFramePoint) -> Self {
        Self(Shape::point(p.0))
    }

    /// A sphere of `radius` [m] about `center`.
    #[staticmethod]
    fn sphere(center: PyFramePoint, radius: f64) -> PyResult<Self> {
        Shape::sphere(center.0, radius)
            .map(Self)
            .map_err(errors::geometry)
    }

    /// The segment from `a` to `b` (both on one frame).
    #[staticmethod]
    fn segment(a: PyFramePoint, b: PyFramePoint) -> PyResult<Self> {
        Shape::segment(a.0, b.0).map(Self).map_err(errors::geometry)
    }

    /// A capsule: the points within `radius` [m] of the segment `a`-`b`.
    #[staticmethod]
    fn capsule(a: PyFramePoint, b: PyFramePoint, radius: f64) -> PyResult<Self> {
        Shape::capsule(a.0, b.0, radius)
            .map(Self)
            .map_err(errors::geometry)
    }

    /// The infinite line through `a` and `b`.
    #[staticmethod]
    fn line(a: PyFramePoint, b: PyFramePoint) -> PyResult<Self> {
        Shape::line(a.0, b.0).map(Self).map_err(errors::geometry)
    }

    /// The half-space below the plane through `point` [m] with `normal`
    /// (outward), both in `frame`.
    #[staticmethod]
    fn plane(frame: PyFrameId, point: Vector<'_>, normal: Vector<'_>) -> PyResult<Self> {
        let p = convert::vector3(&point, "point")?;
        let n = convert::vector3(&normal, "normal")?;
        Shape::plane(frame.0, p, n)
            .map(Self)
            .map_err(errors::geometry)
    }

    /// A box of edge lengths `size` [m] centred at `origin` in `frame`.
    #[staticmethod]
    #[pyo3(name = "box", signature = (frame, size, origin = None))]
    fn cuboid(frame: PyFrameId, size: Vector<'_>, origin: Option<Matrix<'_>>) -> PyResult<Self> {
        let s = convert::vector3(&size, "size")?;
        Shape::cuboid(frame.0, self::origin(origin)?, s)
            .map(Self)
            .map_err(errors::geometry)
    }

    /// A cylinder of `radius` and `length` [m] along `origin`'s z axis,
    /// centred at `origin` in `frame`.
    #[staticmethod]
    #[pyo3(signature = (frame, radius, length, origin = None))]
    fn cylinder(
        frame: PyFrameId,
        radius: f64,
        length: f64,
        origin: Option<Matrix<'_>>,
    ) -> PyResult<Self> {
        Shape::cylinder(frame.0, self::origin(origin)?, radius, length)
            .map(Self)
            .map_err(errors::geometry)
    }

    fn __repr__(&self) -> String {
        format!("Shape({:?})", self.0)
    }
}

/// A named shape of a robot (`<link>_<index>` for a URDF collision).
#[pyclass(name = "NamedShape", module = "hqp", frozen, from_py_object)]
#[derive(Clone)]
pub(crate) struct PyNamedShape(pub(crate) NamedShape);

#[pymethods]
impl PyNamedShape {
    /// `shape` called `name`.
    #[new]
    fn new(name: String, shape: PyShape) -> Self {
        Self(NamedShape::new(name, shape.0))
    }

    /// The name.
    #[getter]
    fn name(&self) -> &str {
        &self.0.name
    }

    /// The shape.
    #[getter]
    fn shape(&self) -> PyShape {
        PyShape(self.0.shape.clone())
    }

    fn __repr__(&self) -> String {
        format!("NamedShape({:?})", self.0.name)
    }
}

/// The URDF's `<collision>` elements of `model` as shapes, meshes as the
/// convex hulls of their vertices. `packages` maps a `package://` name to
/// its folder; `search_dirs` are searched like Pinocchio's package dirs;
/// `relative_to` is the URDF's folder, for relative file names. Returns
/// `(shapes, warnings)`: every element that gave no shape is a warning.
#[pyfunction]
#[pyo3(name = "collision_shapes", signature = (model, *, packages = None, search_dirs = None, relative_to = None))]
fn py_collision_shapes(
    model: &PyModel,
    packages: Option<std::collections::HashMap<String, std::path::PathBuf>>,
    search_dirs: Option<Vec<std::path::PathBuf>>,
    relative_to: Option<std::path::PathBuf>,
) -> (Vec<PyNamedShape>, Vec<String>) {
    let mut paths = MeshPaths::new();
    for (name, root) in packages.unwrap_or_default() {
        paths = paths.package(name, root);
    }
    for dir in search_dirs.unwrap_or_default() {
        paths = paths.search_dir(dir);
    }
    if let Some(dir) = relative_to {
        paths = paths.relative_to(dir);
    }
    let c = collision_shapes(&model.0, &paths);
    let warnings = c.warnings.iter().map(|w| errors::message(w)).collect();
    (c.shapes.into_iter().map(PyNamedShape).collect(), warnings)
}

/// Which pairs of shapes are never checked (an SRDF's
/// `<disable_collisions>`, or pairs given in code).
#[pyclass(name = "AllowedCollisions", module = "hqp", frozen, from_py_object)]
#[derive(Clone, Default)]
pub(crate) struct PyAllowedCollisions(pub(crate) AllowedCollisions);

#[pymethods]
impl PyAllowedCollisions {
    /// No pair allowed; `pairs`: `(link_a, link_b)` names to allow.
    #[new]
    #[pyo3(signature = (pairs = None))]
    fn new(pairs: Option<Vec<(String, String)>>) -> Self {
        let mut a = AllowedCollisions::new();
        for (x, y) in pairs.unwrap_or_default() {
            a.allow(&x, &y);
        }
        Self(a)
    }

    /// The matrix of an SRDF file.
    #[staticmethod]
    fn from_srdf_file(path: std::path::PathBuf) -> PyResult<Self> {
        AllowedCollisions::from_srdf_file(path)
            .map(Self)
            .map_err(|e| errors::GeometryError::new_err(errors::message(&e)))
    }

    /// The matrix of an SRDF document.
    #[staticmethod]
    fn from_srdf_string(srdf: &str) -> PyResult<Self> {
        AllowedCollisions::from_srdf_str(srdf)
            .map(Self)
            .map_err(|e| errors::GeometryError::new_err(errors::message(&e)))
    }

    /// Whether links `a` and `b` are never checked.
    fn allows(&self, a: &str, b: &str) -> bool {
        self.0.allows(a, b)
    }

    fn __len__(&self) -> usize {
        self.0.len()
    }
}

/// A straight shaft (an endoscope, a tool): from `pre` (its base, e.g. on
/// the flange) to `post` (its tip), for RCM and insertion tasks.
#[pyclass(name = "Shaft", module = "hqp", frozen, from_py_object)]
#[derive(Clone)]
pub(crate) struct PyShaft(pub(crate) Shaft);

#[pymethods]
impl PyShaft {
    /// The shaft from `pre` to `post`.
    #[new]
    fn new(pre: PyFramePoint, post: PyFramePoint) -> Self {
        Self(Shaft::new(pre.0, post.0))
    }
}

/// A pinhole camera on a frame (z forward, x right, y down in the image):
/// focal lengths `fx`, `fy` and principal point `cx`, `cy` [px], image
/// size `width` x `height` [px].
#[pyclass(name = "PinholeCamera", module = "hqp", frozen, from_py_object)]
#[derive(Clone)]
pub(crate) struct PyPinholeCamera(pub(crate) PinholeCamera);

#[pymethods]
impl PyPinholeCamera {
    /// The camera on `frame`.
    #[new]
    fn new(
        frame: PyFrameId,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: f64,
        height: f64,
    ) -> PyResult<Self> {
        PinholeCamera::new(frame.0, fx, fy, cx, cy, width, height)
            .map(Self)
            .map_err(errors::task)
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyFramePoint>()?;
    m.add_class::<PyShape>()?;
    m.add_class::<PyNamedShape>()?;
    m.add_class::<PyAllowedCollisions>()?;
    m.add_class::<PyShaft>()?;
    m.add_class::<PyPinholeCamera>()?;
    m.add_function(wrap_pyfunction!(py_collision_shapes, m)?)?;
    Ok(())
}

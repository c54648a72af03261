//! Collision meshes as URDFs name them: finding the file, reading it
//! (STL, OBJ, COLLADA) and keeping its convex hull.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::Vector3;

use super::{ConvexHull, GeometryError};
use crate::io::ReadError;

/// Largest mesh file read by default \[bytes\] (64 MiB: a binary STL of
/// about 1.3 million triangles). A larger file is refused with
/// [`MeshError::Read`], read no further than the cap.
pub const MAX_MESH_BYTES: usize = 64 << 20;

/// Where the mesh files of a URDF are found, the way Pinocchio's
/// `package_dirs` and ROS's package path find them.
///
/// * `package://pkg/rest`: `root/rest` for a package `pkg` given with
///   [`MeshPaths::package`], else `dir/pkg/rest` for the first search
///   directory ([`MeshPaths::search_dir`], Pinocchio's convention) where
///   that file exists;
/// * `file:///abs/path` and absolute paths: as written;
/// * relative paths: against [`MeshPaths::relative_to`] (the URDF's
///   folder), else the working directory.
#[derive(Debug, Clone)]
pub struct MeshPaths {
    packages: Vec<(String, PathBuf)>,
    search: Vec<PathBuf>,
    base: Option<PathBuf>,
    max_bytes: usize,
}

impl Default for MeshPaths {
    fn default() -> Self {
        Self::new()
    }
}

impl MeshPaths {
    /// No packages, relative paths from the working directory, files up to
    /// [`MAX_MESH_BYTES`].
    pub fn new() -> Self {
        Self {
            packages: Vec::new(),
            search: Vec::new(),
            base: None,
            max_bytes: MAX_MESH_BYTES,
        }
    }

    /// Package `name` lives in the folder `root` (`package://name/x` is
    /// `root/x`).
    pub fn package(mut self, name: impl Into<String>, root: impl Into<PathBuf>) -> Self {
        self.packages.push((name.into(), root.into()));
        self
    }

    /// A folder that holds packages (`package://name/x` is `dir/name/x`
    /// when that file exists), as in Pinocchio's `package_dirs`.
    pub fn search_dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.search.push(dir.into());
        self
    }

    /// Relative file names are relative to `dir` (the URDF's folder).
    pub fn relative_to(mut self, dir: impl Into<PathBuf>) -> Self {
        self.base = Some(dir.into());
        self
    }

    /// Mesh files larger than `bytes` are refused.
    pub fn max_file_bytes(mut self, bytes: usize) -> Self {
        self.max_bytes = bytes;
        self
    }

    /// The file a URDF `filename` names.
    ///
    /// # Errors
    /// [`MeshError::UnknownPackage`] for a `package://` URI no package or
    /// search directory provides.
    pub fn resolve(&self, filename: &str) -> Result<PathBuf, MeshError> {
        if let Some(rest) = filename.strip_prefix("package://") {
            let (package, inner) = rest.split_once('/').unwrap_or((rest, ""));
            if let Some((_, root)) = self.packages.iter().find(|(n, _)| n == package) {
                return Ok(root.join(inner));
            }
            if let Some(path) = self
                .search
                .iter()
                .map(|d| d.join(package).join(inner))
                .find(|p| p.exists())
            {
                return Ok(path);
            }
            return Err(MeshError::UnknownPackage {
                filename: filename.to_owned(),
                package: package.to_owned(),
            });
        }
        let path = Path::new(filename.strip_prefix("file://").unwrap_or(filename));
        Ok(match &self.base {
            Some(base) if path.is_relative() => base.join(path),
            _ => path.to_owned(),
        })
    }

    /// Reads the mesh `filename` names and returns the convex hull of its
    /// vertices, each multiplied by `scale` (URDF `<mesh scale>`).
    ///
    /// # Errors
    /// [`MeshError`]: the file cannot be found or read, is larger than the
    /// cap, is not STL, OBJ or COLLADA, does not parse, or its vertices
    /// (scaled) give no hull (none, NaN, all on one plane).
    pub fn load_hull(&self, filename: &str, scale: [f64; 3]) -> Result<Arc<ConvexHull>, MeshError> {
        let path = self.resolve(filename)?;
        load_hull_file(&path, scale, self.max_bytes)
    }
}

/// Reads the mesh file `path` (at most `max_bytes`) and returns the convex
/// hull of its vertices times `scale`.
///
/// # Errors
/// As [`MeshPaths::load_hull`].
pub fn load_hull_file(
    path: &Path,
    scale: [f64; 3],
    max_bytes: usize,
) -> Result<Arc<ConvexHull>, MeshError> {
    if !scale.iter().all(|s| s.is_finite() && *s != 0.0) {
        return Err(MeshError::Hull {
            path: path.to_owned(),
            source: GeometryError::InvalidParameter {
                name: "mesh scale",
                reason: "every factor must be finite and nonzero",
            },
        });
    }
    let format = Format::of(path).ok_or_else(|| MeshError::UnsupportedFormat {
        path: path.to_owned(),
    })?;
    let bytes = crate::io::read_bounded(path, max_bytes)?;
    let points = vertices(&bytes, path, format)?;
    let scaled: Vec<Vector3<f64>> = points
        .iter()
        .map(|p| {
            Vector3::new(
                f64::from(p[0]) * scale[0],
                f64::from(p[1]) * scale[1],
                f64::from(p[2]) * scale[2],
            )
        })
        .collect();
    ConvexHull::from_points(&scaled)
        .map(Arc::new)
        .map_err(|source| MeshError::Hull {
            path: path.to_owned(),
            source,
        })
}

#[derive(Debug, Clone, Copy)]
enum Format {
    Stl,
    Obj,
    Collada,
}

impl Format {
    fn of(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "stl" => Some(Format::Stl),
            "obj" => Some(Format::Obj),
            "dae" => Some(Format::Collada),
            _ => None,
        }
    }
}

/// Every vertex of every mesh in the file (f32, as the formats store them).
fn vertices(bytes: &[u8], path: &Path, format: Format) -> Result<Vec<[f32; 3]>, MeshError> {
    let loader = mesh_loader::Loader::default().merge_meshes(true);
    let parse = |e: std::io::Error| MeshError::Parse {
        path: path.to_owned(),
        reason: e.to_string(),
    };
    let scene = match format {
        Format::Stl => loader.load_stl_from_slice(bytes, path),
        Format::Collada => loader.load_collada_from_slice(bytes, path),
        // Material libraries are not needed for a hull: never open them.
        Format::Obj => loader.load_obj_from_slice_with_reader(bytes, path, |_| {
            Err::<Vec<u8>, _>(std::io::Error::other("material files are not read"))
        }),
    }
    .map_err(parse)?;
    Ok(scene
        .meshes
        .into_iter()
        .flat_map(|m| m.vertices.into_iter())
        .collect())
}

/// A collision mesh that could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MeshError {
    /// A `package://` URI whose package is not given.
    #[error("mesh `{filename}`: package `{package}` is not in the mesh paths")]
    UnknownPackage {
        /// The file name as the URDF writes it.
        filename: String,
        /// The package it names.
        package: String,
    },
    /// The file cannot be read (missing, not a regular file, larger than
    /// the cap).
    #[error("mesh: {0}")]
    Read(#[from] ReadError),
    /// A file that is not `.stl`, `.obj` or `.dae`.
    #[error("mesh `{}`: not STL, OBJ or COLLADA", path.display())]
    UnsupportedFormat {
        /// The file.
        path: PathBuf,
    },
    /// The file does not parse.
    #[error("mesh `{}` does not parse: {reason}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        reason: String,
    },
    /// The vertices give no hull (none, non-finite, flat), or the scale is
    /// zero or not finite.
    #[error("mesh `{}`: {source}", path.display())]
    Hull {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: GeometryError,
    },
}

//! The distance shapes of a model's URDF `<collision>` elements, meshes
//! loaded as convex hulls.

use super::{MeshError, MeshPaths, Shape};
use crate::model::{CollisionGeometry, FrameId, Model};

/// A shape with a name: a link's collision element (`<link>_<index>`, as
/// Pinocchio names them) or an obstacle.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedShape {
    /// The name, for reading results.
    pub name: String,
    /// The shape.
    pub shape: Shape,
}

impl NamedShape {
    /// A shape called `name`.
    pub fn new(name: impl Into<String>, shape: Shape) -> Self {
        Self {
            name: name.into(),
            shape,
        }
    }
}

/// A `<collision>` element [`collision_shapes`] gave no shape for.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ShapeWarning {
    /// A mesh that could not be loaded: missing file, unknown package, too
    /// large, unparsable, or no hull.
    #[error("link `{link}` collision {index}: mesh `{filename}` not loaded: {source}")]
    MeshNotLoaded {
        /// The link.
        link: String,
        /// The element's index among the link's collisions.
        index: usize,
        /// The file name as the URDF writes it.
        filename: String,
        /// Why.
        #[source]
        source: MeshError,
    },
    /// A primitive with no volume or a non-finite size (a zero-size box or
    /// cylinder).
    #[error("link `{link}` collision {index}: {reason}")]
    Degenerate {
        /// The link.
        link: String,
        /// The element's index among the link's collisions.
        index: usize,
        /// What is wrong.
        reason: &'static str,
    },
}

/// The shapes of a model's collision elements and what could not be made.
#[derive(Debug, Default)]
pub struct CollisionShapes {
    /// One shape per element that gave one, named `<link>_<index>`, in
    /// model order.
    pub shapes: Vec<NamedShape>,
    /// The frame of each shape's link (parallel to `shapes`).
    pub links: Vec<FrameId>,
    /// One warning per element that gave none: nothing is dropped
    /// silently.
    pub warnings: Vec<ShapeWarning>,
}

/// The distance shapes of every `<collision>` element of `model`: spheres,
/// capsules, boxes and cylinders exactly ([`Shape::from_collision`]),
/// meshes as the convex hull of their vertices times their scale, found
/// through `paths`. Meshes named by several elements are loaded once.
pub fn collision_shapes(model: &Model, paths: &MeshPaths) -> CollisionShapes {
    let mut out = CollisionShapes::default();
    let mut loaded: Vec<(&str, [f64; 3], std::sync::Arc<super::ConvexHull>)> = Vec::new();
    let collisions: Vec<_> = model.collisions().collect();
    let mut names = Vec::new();
    for c in &collisions {
        names.push(model.frame_name(c.link).unwrap_or("?").to_owned());
    }
    for (c, link) in collisions.iter().zip(names) {
        let name = format!("{link}_{}", c.index);
        let shape = match &c.geometry {
            CollisionGeometry::Mesh { filename, scale } => {
                let cached = loaded
                    .iter()
                    .find(|(f, s, _)| f == filename && s == scale)
                    .map(|(_, _, h)| h.clone());
                let hull = match cached {
                    Some(h) => Ok(h),
                    None => paths.load_hull(filename, *scale).inspect(|h| {
                        loaded.push((filename.as_str(), *scale, h.clone()));
                    }),
                };
                match hull {
                    Ok(hull) => Shape::convex(c.link, c.origin, hull).ok(),
                    Err(source) => {
                        out.warnings.push(ShapeWarning::MeshNotLoaded {
                            link,
                            index: c.index,
                            filename: filename.clone(),
                            source,
                        });
                        continue;
                    }
                }
            }
            _ => Shape::from_collision(c),
        };
        match shape {
            Some(shape) => {
                out.shapes.push(NamedShape::new(name, shape));
                out.links.push(c.link);
            }
            None => out.warnings.push(ShapeWarning::Degenerate {
                link,
                index: c.index,
                reason: "a primitive with a zero or non-finite size has no distance",
            }),
        }
    }
    out
}

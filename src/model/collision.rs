//! The `<collision>` geometry of URDF links, kept for distance constraints
//! (see [`Shape::from_collision`](crate::geometry::Shape::from_collision)).

use nalgebra::Isometry3;

use super::FrameId;

/// A link's collision geometry as the URDF gives it (URDF specification,
/// `<geometry>`), in the collision element's own frame.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum CollisionGeometry {
    /// `<sphere radius>` \[m\], centred on the origin.
    Sphere {
        /// Radius \[m\].
        radius: f64,
    },
    /// `<cylinder radius length>` \[m\], along the origin's z axis, centred.
    Cylinder {
        /// Radius \[m\].
        radius: f64,
        /// Length \[m\].
        length: f64,
    },
    /// `<capsule radius length>` \[m\] (not in the URDF specification, but
    /// read by urdfdom's newer parsers and Drake): a cylinder of `length`
    /// along z with hemispherical caps.
    Capsule {
        /// Radius \[m\].
        radius: f64,
        /// Length of the cylindrical part \[m\].
        length: f64,
    },
    /// `<box size>` \[m\], centred.
    Box {
        /// Edge lengths along x, y, z \[m\].
        size: [f64; 3],
    },
    /// `<mesh filename scale>`: the file as written (a `package://` URI,
    /// a `file://` URI or a path relative to the URDF), loaded by
    /// [`collision_shapes`](crate::geometry::collision_shapes); `scale`
    /// multiplies the mesh's coordinates along its x, y, z (default 1; a
    /// negative factor mirrors, 0 is refused with a
    /// [`ModelWarning::CollisionSkipped`](crate::model::ModelWarning::CollisionSkipped)).
    Mesh {
        /// The `filename` attribute.
        filename: String,
        /// The `scale` attribute (`[1, 1, 1]` when absent).
        scale: [f64; 3],
    },
}

/// One `<collision>` element of a link.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// The link's frame.
    pub link: FrameId,
    /// `link_from_collision`: the element's `<origin>`.
    pub origin: Isometry3<f64>,
    /// Its geometry.
    pub geometry: CollisionGeometry,
    /// Its position among the link's `<collision>` elements, in file order
    /// from 0 (Pinocchio names it `<link>_<index>`).
    pub index: usize,
}

/// A collision as stored in the model (frame index, not id).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StoredCollision {
    pub(crate) frame: usize,
    pub(crate) origin: Isometry3<f64>,
    pub(crate) geometry: CollisionGeometry,
    pub(crate) index: usize,
}

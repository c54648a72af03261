//! The `<collision>` geometry of URDF links, kept for distance constraints
//! (see [`Shape::from_collision`](crate::geometry::Shape::from_collision)).

use nalgebra::Isometry3;

use super::FrameId;

/// A link's collision geometry as the URDF gives it (URDF specification,
/// `<geometry>`), in the collision element's own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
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
    /// `<mesh>`: kept as a record only (no distance for it).
    Mesh,
}

/// One `<collision>` element of a link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Collision {
    /// The link's frame.
    pub link: FrameId,
    /// `link_from_collision`: the element's `<origin>`.
    pub origin: Isometry3<f64>,
    /// Its geometry.
    pub geometry: CollisionGeometry,
}

/// A collision as stored in the model (frame index, not id).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StoredCollision {
    pub(crate) frame: usize,
    pub(crate) origin: Isometry3<f64>,
    pub(crate) geometry: CollisionGeometry,
}

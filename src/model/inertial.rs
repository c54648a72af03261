//! The mass of URDF links, kept for the centre of mass
//! ([`KinematicState::center_of_mass`](super::KinematicState::center_of_mass)).

use nalgebra::Vector3;

/// The mass properties of one link that the centre of mass needs, read from
/// its URDF `<inertial>` element: the `<mass value>` and the position of the
/// `<origin xyz>` (the `rpy` of that origin turns the inertia tensor only,
/// it does not move the centre of mass; the tensor itself is not read).
///
/// A link without `<inertial>` is massless, as urdfdom and Pinocchio load
/// it; frames attached in code are massless too.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct Inertial {
    /// Mass \[kg\]: finite and >= 0.
    pub mass: f64,
    /// Centre of mass of the link in the link's own frame \[m\]: finite.
    pub center_of_mass: Vector3<f64>,
}

impl Inertial {
    pub(crate) fn new(mass: f64, center_of_mass: Vector3<f64>) -> Self {
        Self {
            mass,
            center_of_mass,
        }
    }
}

//! Geometry for distance constraints: closest points between points,
//! segments, lines and planes ([`closest`]), and shapes fixed on model
//! frames whose distance and its Jacobian the constraints use
//! ([`Shape`], [`ShapePair`]).
//!
//! All coordinates are in the model's base frame \[m\] unless a field says
//! "frame coordinates". Distances between surfaces are the distances of the
//! shapes' axes minus their radii (capsules are sphere-swept segments,
//! Ericson, *Real-Time Collision Detection*, sec. 4.5), so a capsule pair
//! keeps a well-defined normal while the surfaces overlap.

pub mod closest;
mod pairs;
mod shape;

pub use pairs::self_collision_pairs;
pub use shape::{Separation, Shape, ShapePair, TOUCHING};

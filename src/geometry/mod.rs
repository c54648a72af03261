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
//!
//! # Example: self-collision rows from a URDF's collision spheres and cylinders
//!
//! ```
//! use hqp::constraints::{DistanceConstraint, JointVelocityLimit};
//! use hqp::geometry::Shape;
//! use hqp::model::{KinematicState, Model};
//! use hqp::solver::{Hqp, HqpSettings};
//! use std::sync::Arc;
//!
//! let urdf = r#"<robot name="arm"><link name="base"/>
//!   <link name="l1"><collision><origin xyz="0 0 0.2"/>
//!     <geometry><cylinder radius="0.04" length="0.4"/></geometry></collision></link>
//!   <link name="l2"/>
//!   <link name="l3"><collision><geometry><sphere radius="0.05"/></geometry></collision></link>
//!   <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
//!     <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1"/></joint>
//!   <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
//!     <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="1"/></joint>
//!   <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
//!     <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="1"/></joint>
//! </robot>"#;
//! let model = Arc::new(Model::from_urdf_str(urdf)?);
//! // The cylinder becomes a capsule, the sphere stays a sphere.
//! let shapes: Vec<Shape> = model.collisions().filter_map(|c| Shape::from_collision(&c)).collect();
//! // l1 and l3 are two joints apart: one pair, kept 2 cm apart.
//! let rows = DistanceConstraint::self_collision(&model, &shapes, 0.02)?;
//! assert_eq!(rows.len(), 1);
//! let mut builder = Hqp::builder(&model);
//! for row in rows {
//!     builder.constraint(0, row);
//! }
//! builder.constraint(0, JointVelocityLimit::from_model(&model)?);
//! let mut hqp = builder.build(HqpSettings::default())?;
//! let mut state = KinematicState::new(model.clone());
//! state.update(&[0.0, 1.0, 2.0])?;
//! let mut qdot = [0.0; 3];
//! hqp.solve(&state, 0.002, &mut qdot)?;
//! # Ok::<(), hqp::Error>(())
//! ```

pub mod closest;
mod pairs;
mod shape;

pub use pairs::self_collision_pairs;
pub use shape::{Separation, Shape, ShapePair, TOUCHING};

//! Geometry for distance constraints: closest points between points,
//! segments, lines and planes ([`closest`]), convex solids (boxes,
//! cylinders, convex hulls of meshes) through parry's GJK and EPA, shapes
//! fixed on model frames whose distance and its Jacobian the constraints
//! use ([`Shape`], [`ShapePair`]), the shapes of a URDF's `<collision>`
//! elements with their meshes ([`collision_shapes`], [`MeshPaths`]), and
//! which link pairs may touch ([`AllowedCollisions`], from an SRDF).
//!
//! This module depends only on the model; tasks and constraints build on
//! it, never the reverse.
//!
//! All coordinates are in the model's base frame \[m\] unless a field says
//! "frame coordinates". Distances between surfaces are the distances of the
//! shapes' axes minus their radii (capsules are sphere-swept segments,
//! Ericson, *Real-Time Collision Detection*, sec. 4.5), so a capsule pair
//! keeps a well-defined normal while the surfaces overlap. Distances with a
//! solid are signed too: negative is the penetration depth (EPA). A mesh is
//! its convex hull: the distance is exact for the hull and conservative
//! for the mesh.
//!
//! # Example: self-collision rows from a URDF's collision elements
//!
//! ```
//! use hqp::constraints::{CollisionConstraint, JointVelocityLimit};
//! use hqp::geometry::{AllowedCollisions, MeshPaths, collision_shapes};
//! use hqp::model::{KinematicState, Model};
//! use hqp::solver::{Hqp, HqpSettings};
//! use std::sync::Arc;
//!
//! let urdf = r#"<robot name="arm"><link name="base"/>
//!   <link name="l1"><collision><origin xyz="0 0 0.2"/>
//!     <geometry><cylinder radius="0.04" length="0.4"/></geometry></collision></link>
//!   <link name="l2"/>
//!   <link name="l3"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
//!   <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
//!     <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1"/></joint>
//!   <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
//!     <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="1"/></joint>
//!   <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
//!     <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="1"/></joint>
//! </robot>"#;
//! let model = Arc::new(Model::from_urdf_str(urdf)?);
//! // The cylinder and the box as themselves (meshes would be loaded
//! // through the paths, as convex hulls).
//! let found = collision_shapes(&model, &MeshPaths::new());
//! assert!(found.warnings.is_empty());
//! assert_eq!(found.shapes[1].name, "l3_0");
//! // l1 and l3 are two joints apart: one pair, kept 2 cm apart, in at most
//! // 4 rows whatever the number of shapes.
//! let set = CollisionConstraint::self_collision(
//!     &model,
//!     found.shapes,
//!     &AllowedCollisions::new(),
//!     4,
//!     0.02,
//! )?;
//! let mut builder = Hqp::builder(&model);
//! let rows = builder.constraint(0, set);
//! builder.constraint(0, JointVelocityLimit::from_model(&model)?);
//! let mut hqp = builder.build(HqpSettings::default())?;
//! let mut state = KinematicState::new(model.clone());
//! state.update(&[0.0, 1.0, 2.0])?;
//! let mut qdot = [0.0; 3];
//! hqp.solve(&state, 0.002, &mut qdot)?;
//! for pair in hqp.constraint(rows)?.pairs() {
//!     println!("{} - {}: {:.3} m", pair.a, pair.b, pair.separation.distance);
//! }
//! # Ok::<(), hqp::Error>(())
//! ```

mod acm;
pub mod closest;
mod error;
mod frame_point;
mod link_shapes;
mod mesh;
mod pairs;
mod shape;
mod solid;

pub use acm::{AllowedCollisions, MAX_SRDF_BYTES, SrdfError, pairs_in_contact};
pub use error::GeometryError;
pub use frame_point::FramePoint;
pub use link_shapes::{CollisionShapes, NamedShape, ShapeWarning, collision_shapes};
pub use mesh::{MAX_MESH_BYTES, MeshError, MeshPaths, load_hull_file};
pub(crate) use pairs::PairFilter;
pub use pairs::self_collision_pairs;
pub(crate) use shape::{JacobianScratch, SolidBounds, distance_jacobian, separation_between};
pub use shape::{Separation, Shape, ShapePair, TOUCHING};
pub use solid::{ConvexHull, MAX_HULL_POINTS};

//! URDF `<collision>` elements as distance shapes, and the self-collision
//! pairs: what is read, what is skipped with a warning, primitives as
//! exact solids, and which link pairs are checked.

use hqp::constraints::CollisionConstraint;
use hqp::geometry::{AllowedCollisions, NamedShape, Shape, self_collision_pairs};
use hqp::model::{CollisionGeometry, KinematicState, Model, ModelWarning};
use hqp::nalgebra::{Point3, Vector3};
use std::sync::Arc;

const URDF: &str = r#"<robot name="arm">
  <link name="base"/>
  <link name="l1">
    <visual><geometry><cylinder radius="9" length="9"/></geometry></visual>
    <collision>
      <origin xyz="0 0 0.2" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.04" length="0.3"/></geometry>
    </collision>
  </link>
  <link name="l2">
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
    <collision><origin xyz="0.1 0 0"/><geometry><box size="0.1 0.2 0.3"/></geometry></collision>
    <collision><geometry><capsule radius="0.02" length="0.1"/></geometry></collision>
  </link>
  <link name="l2_tool"/>
  <link name="l3">
    <collision><geometry><mesh filename="package://arm/l3.stl"/></geometry></collision>
    <collision><geometry><sphere radius="-1"/></geometry></collision>
    <collision><origin xyz="0 0 0"/></collision>
    <collision><geometry><sphere radius="nan"/></geometry></collision>
    <collision><geometry><sphere radius="0.03"/></geometry></collision>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="1"/></joint>
  <joint name="tool" type="fixed"><parent link="l2"/><child link="l2_tool"/>
    <origin xyz="0 0 0.1"/></joint>
  <joint name="j3" type="revolute"><parent link="l2_tool"/><child link="l3"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="1"/></joint>
</robot>"#;

#[test]
fn collisions_are_read_and_bad_ones_skipped_with_a_warning() {
    let model = Model::from_urdf_str(URDF).unwrap();
    let c: Vec<_> = model.collisions().collect();
    let names: Vec<&str> = c
        .iter()
        .map(|c| model.frame_name(c.link).unwrap())
        .collect();
    assert_eq!(names, ["l1", "l2", "l2", "l2", "l3", "l3"]);
    assert_eq!(
        c[0].geometry,
        CollisionGeometry::Cylinder {
            radius: 0.04,
            length: 0.3
        }
    );
    assert_eq!(c[1].geometry, CollisionGeometry::Sphere { radius: 0.05 });
    assert_eq!(
        c[2].geometry,
        CollisionGeometry::Box {
            size: [0.1, 0.2, 0.3]
        }
    );
    assert_eq!(
        c[4].geometry,
        CollisionGeometry::Mesh {
            filename: "package://arm/l3.stl".into(),
            scale: [1.0; 3]
        }
    );
    // Each element's position among its link's <collision> elements, in
    // file order, skipped ones counted (Pinocchio's `<link>_<index>`).
    let index: Vec<usize> = c.iter().map(|c| c.index).collect();
    assert_eq!(index, [0, 0, 1, 2, 0, 4]);
    assert_eq!(c[5].geometry, CollisionGeometry::Sphere { radius: 0.03 });
    let skipped: Vec<(usize, &str)> = model
        .warnings()
        .iter()
        .filter_map(|w| match w {
            ModelWarning::CollisionSkipped { line, reason, .. } => Some((*line, reason.as_str())),
            _ => None,
        })
        .collect();
    assert_eq!(skipped.len(), 3, "{skipped:?}");
    assert!(skipped[0].1.contains("negative radius"), "{skipped:?}");
    assert!(skipped[1].1.contains("no <geometry>"), "{skipped:?}");
    assert_eq!(skipped[0].0, 18, "the line of the element");
}

#[test]
fn primitives_are_exact_solids_and_a_mesh_needs_its_file() {
    let model = Arc::new(Model::from_urdf_str(URDF).unwrap());
    let c: Vec<_> = model.collisions().collect();
    let Some(Shape::Cylinder {
        frame,
        origin,
        radius,
        half_length,
    }) = Shape::from_collision(&c[0])
    else {
        panic!("a cylinder stays a cylinder");
    };
    assert_eq!(
        (frame, origin, radius, half_length),
        (c[0].link, c[0].origin, 0.04, 0.15)
    );
    // rpy (pi/2, 0, 0) turns the axis onto the link's -y.
    let local = c[0].origin * Vector3::z();
    assert!((local - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
    let Some(Shape::Box { half_extents, .. }) = Shape::from_collision(&c[2]) else {
        panic!("a box stays a box");
    };
    assert_eq!(half_extents, Vector3::new(0.05, 0.1, 0.15));
    assert!(
        matches!(Shape::from_collision(&c[1]), Some(Shape::Sphere { radius, .. }) if radius == 0.05)
    );
    assert!(
        matches!(Shape::from_collision(&c[3]), Some(Shape::Capsule { radius, .. }) if radius == 0.02)
    );
    assert!(Shape::from_collision(&c[4]).is_none());
    // The cylinder's distance to a point on its axis beyond its flat end is
    // the axial gap, not the capsule's (which would be 0.04 m less).
    let mut state = KinematicState::new(model.clone());
    state.update(&[0.3, -0.4, 0.5]).unwrap();
    let link = state.frame_pose(c[0].link).unwrap();
    let beyond = (link * c[0].origin * Point3::new(0.0, 0.0, 0.15 + 0.1)).coords;
    let local = link.inverse_transform_point(&Point3::from(beyond)).coords;
    let point = Shape::point(hqp::tasks::FramePoint::new(c[0].link, local));
    let mut pair =
        hqp::geometry::ShapePair::new(Shape::from_collision(&c[0]).unwrap(), point).unwrap();
    let d = pair.separation(&state).unwrap().distance;
    assert!((d - 0.1).abs() < 1e-9, "{d}");
}

#[test]
fn self_collision_pairs_skip_one_body_and_parent_child_bodies() {
    let model = Model::from_urdf_str(URDF).unwrap();
    let shapes: Vec<Shape> = model
        .collisions()
        .filter_map(|c| Shape::from_collision(&c))
        .collect();
    // l1 cylinder, l2 sphere, box and capsule, l3 sphere.
    assert_eq!(shapes.len(), 5);
    let tool = model.frame_id("l2_tool").unwrap();
    let mut with_tool = shapes.clone();
    with_tool.push(Shape::sphere(hqp::tasks::FramePoint::origin(tool), 0.01).unwrap());
    // l1-l2 and l2-l3 are joined by one joint (l2_tool is l2's body through
    // a fixed joint); l2's two shapes share a body. Only l1-l3 remains.
    assert_eq!(self_collision_pairs(&model, &shapes).unwrap(), vec![(0, 4)]);
    assert_eq!(
        self_collision_pairs(&model, &with_tool).unwrap(),
        vec![(0, 4)]
    );
    let named: Vec<NamedShape> = shapes
        .iter()
        .enumerate()
        .map(|(i, s)| NamedShape::new(format!("s{i}"), s.clone()))
        .collect();
    let set =
        CollisionConstraint::self_collision(&model, named, &AllowedCollisions::new(), 3, 0.01)
            .unwrap();
    assert_eq!(hqp::constraints::Constraint::dim(&set), 3);
    // A frame of another model is refused.
    let other = Model::from_urdf_str(URDF).unwrap();
    assert!(self_collision_pairs(&other, &shapes).is_err());
}

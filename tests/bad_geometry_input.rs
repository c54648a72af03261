//! Geometry at the edge of `f64` (issue 25): `ShapePair::separation` of
//! two points 2e300 m apart used to give distance `inf` and a zero normal.
//! Finite poses give a finite distance and a unit normal, or a typed error
//! when the distance itself does not fit in `f64`.

use std::sync::Arc;

use hqp::geometry::{GeometryError, Shape, ShapePair};
use hqp::model::{KinematicState, Model};
use hqp::nalgebra::Vector3;
use hqp::tasks::FramePoint;

const URDF: &str = r#"<robot name="one">
  <link name="base"/><link name="a"/>
  <joint name="ax" type="prismatic"><parent link="base"/><child link="a"/>
    <axis xyz="1 0 0"/><limit lower="-5" upper="5" velocity="1"/></joint>
</robot>"#;

fn pair_of_points(x_a: f64, x_b: f64) -> (ShapePair, KinematicState) {
    let model = Arc::new(Model::from_urdf_str(URDF).unwrap());
    let state = KinematicState::new(model.clone());
    let a = model.frame_id("a").unwrap();
    let base = model.base();
    let sa = Shape::point(FramePoint::new(a, Vector3::new(x_a, 0.0, 0.0)));
    let sb = Shape::point(FramePoint::new(base, Vector3::new(x_b, 0.0, 0.0)));
    let mut pair = ShapePair::new(sa, sb).unwrap();
    pair.prepare(&model).unwrap();
    (pair, state)
}

#[test]
fn two_points_2e300_m_apart_are_2e300_m_apart_with_a_unit_normal() {
    for (xa, xb) in [(1e300, -1e300), (2e300, 0.0), (1e200, -1e200), (3.0, -1.0)] {
        let (mut pair, state) = pair_of_points(xa, xb);
        let sep = pair.separation(&state).unwrap();
        let expected = xa - xb;
        assert!(
            ((sep.distance - expected) / expected).abs() < 1e-15,
            "{xa} vs {xb}: {}",
            sep.distance
        );
        assert!(
            (sep.normal - Vector3::x()).norm() < 1e-15,
            "{xa} vs {xb}: {:?}",
            sep.normal
        );
        let mut j = vec![0.0; state.dof()];
        pair.jacobian(&state, &sep, &mut j).unwrap();
        assert!(j.iter().all(|v| v.is_finite()), "{j:?}");
    }
}

#[test]
fn a_distance_past_f64_max_is_a_typed_error() {
    let (mut pair, state) = pair_of_points(1e308, -1e308);
    let e = pair.separation(&state).unwrap_err();
    assert!(matches!(e, GeometryError::Degenerate { .. }), "{e:?}");
}

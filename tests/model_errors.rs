//! Every bad model input returns its own `ModelError` variant.

mod common;

use std::sync::Arc;

use faer::Mat;
use hqp::model::{JacobianFrame, KinematicState, Model, ModelError, UrdfOptions};
use nalgebra::Isometry3;

fn two_joint(joint2: &str) -> String {
    format!(
        r#"<robot name="r">
  <link name="base"/><link name="a"/><link name="b"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  {joint2}
</robot>"#
    )
}

fn err(xml: &str) -> ModelError {
    Model::from_urdf_str(xml).expect_err("must be rejected")
}

#[test]
fn malformed_xml_is_a_parse_error() {
    assert!(matches!(
        err("<robot name='x'><link name="),
        ModelError::Parse { .. }
    ));
    assert!(matches!(
        err("<robot name='x'><link name='a'></robot>"),
        ModelError::Parse { line: Some(1), .. }
    ));
    assert!(matches!(
        err("not xml at all"),
        ModelError::NoRobotElement { .. }
    ));
}

#[test]
fn unreadable_file_is_an_io_error() {
    let e = Model::from_urdf_file("/nonexistent/robot.urdf").unwrap_err();
    assert!(matches!(e, ModelError::Io { .. }));
}

#[test]
fn unknown_tip_lists_the_links() {
    let e = Model::from_urdf_file_with_options(
        common::VS050_URDF,
        &UrdfOptions::new().with_tip("tool0"),
    )
    .unwrap_err();
    match &e {
        ModelError::UnknownLink { name, available } => {
            assert_eq!(name, "tool0");
            assert!(available.contains("flange") && available.contains("J3"));
        }
        other => panic!("wrong variant {other:?}"),
    }
    assert!(e.to_string().contains("links are: world, base_link, J1"));
}

#[test]
fn unknown_base_is_reported() {
    let e = Model::from_urdf_file_with_options(
        common::VS050_URDF,
        &UrdfOptions::new().with_base("nope"),
    )
    .unwrap_err();
    assert!(matches!(e, ModelError::UnknownLink { ref name, .. } if name == "nope"));
}

#[test]
fn base_below_tip_has_no_path() {
    let e = Model::from_urdf_file_with_options(
        common::VS050_URDF,
        &UrdfOptions::new().with_base("J4").with_tip("J2"),
    )
    .unwrap_err();
    assert!(matches!(e, ModelError::NoPath { .. }));
}

#[test]
fn revolute_joint_without_limit_is_detected() {
    let xml = two_joint(
        r#"<joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/></joint>"#,
    );
    assert!(matches!(err(&xml), ModelError::MissingLimits { ref joint } if joint == "j2"));
}

/// Reversed limits load as the range they span, with a warning (urdfdom
/// and Pinocchio load them; tests/bad_model_input.rs has the Pioneer case).
#[test]
fn inverted_limits_load_swapped_with_a_warning() {
    let xml = two_joint(
        r#"<joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/><limit lower="1" upper="-1" velocity="1" effort="1"/></joint>"#,
    );
    let model = hqp::model::Model::from_urdf_str(&xml).unwrap();
    let j2 = model.joints().iter().find(|j| j.name == "j2").unwrap();
    assert_eq!((j2.lower, j2.upper), (-1.0, 1.0));
    assert!(
        model
            .warnings()
            .contains(&hqp::model::ModelWarning::ReversedLimits {
                joint: "j2".into(),
                lower: -1.0,
                upper: 1.0
            }),
        "{:?}",
        model.warnings()
    );
}

#[test]
fn non_finite_axis_is_an_invalid_element() {
    let xml = two_joint(
        r#"<joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 NaN 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>"#,
    );
    let e = err(&xml);
    assert!(
        matches!(&e, ModelError::InvalidElement { element, line: Some(5), .. } if element == "<axis> of joint `j2`"),
        "{e:?}"
    );
}

#[test]
fn non_finite_origin_is_rejected() {
    let xml = two_joint(
        r#"<joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 inf 0"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>"#,
    );
    let e = err(&xml);
    assert!(
        matches!(&e, ModelError::InvalidElement { element, .. } if element == "<origin> of joint `j2`"),
        "{e:?}"
    );
    assert!(e.to_string().contains("`inf` is not finite"), "{e}");
}

#[test]
fn spherical_joint_is_unsupported() {
    let xml = two_joint(
        r#"<joint name="j2" type="spherical"><parent link="a"/><child link="b"/></joint>"#,
    );
    assert!(matches!(
        err(&xml),
        ModelError::UnsupportedJoint {
            kind: "spherical",
            ..
        }
    ));
}

#[test]
fn a_tree_loads_whole_and_a_tip_selects_a_chain() {
    let xml = two_joint(
        r#"<link name="c"/>
        <joint name="j2" type="prismatic"><parent link="a"/><child link="b"/><limit lower="0" upper="1" velocity="1"/></joint>
        <joint name="j3" type="revolute"><parent link="a"/><child link="c"/><limit lower="0" upper="1" velocity="1"/></joint>"#,
    );
    let tree = Model::from_urdf_str(&xml).unwrap();
    assert_eq!(tree.nv(), 3);
    assert_eq!(tree.tip(), None, "two leaves: no single tip");
    // Choosing the tip keeps the chain to it; the other branch's movable
    // joint and its link are left out.
    let model = Model::from_urdf_str_with_options(&xml, &UrdfOptions::new().with_tip("b")).unwrap();
    assert_eq!(model.joint_names().collect::<Vec<_>>(), ["j1", "j2"]);
    assert!(model.frame_id("c").is_err());
    assert_eq!(model.frame_name(model.tip().unwrap()).unwrap(), "b");
}

#[test]
fn joint_vectors_are_checked() {
    let model = Arc::new(common::vs050());
    let mut state = KinematicState::new(model.clone());
    assert!(matches!(
        state.update(&[0.0; 5]),
        Err(ModelError::WrongLength {
            expected: 6,
            actual: 5
        })
    ));
    assert!(matches!(
        state.update(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]),
        Err(ModelError::NonFiniteJoint { index: 2 })
    ));
    assert!(matches!(
        state.update(&[0.0, 0.0, 0.0, f64::INFINITY, 0.0, 0.0]),
        Err(ModelError::NonFiniteJoint { index: 3 })
    ));
}

#[test]
fn frames_are_checked() {
    let mut model = common::vs050();
    let e = model.frame_id("camera").unwrap_err();
    assert!(matches!(e, ModelError::UnknownFrame { .. }));
    assert!(e.to_string().contains("flange"));
    let flange = model.frame_id("flange").unwrap();
    assert!(matches!(
        model.attach_frame("J3", flange, Isometry3::identity()),
        Err(ModelError::DuplicateFrame { .. })
    ));
    let mut nan = Isometry3::identity();
    nan.translation.vector.x = f64::NAN;
    assert!(matches!(
        model.attach_frame("bad", flange, nan),
        Err(ModelError::NonFinite { .. })
    ));

    // A frame id of another load of the same URDF is foreign, never the
    // frame with the same index; so is one of a clone that attached a frame
    // after cloning, while the ids both share stay valid in both.
    let mut other = common::vs050();
    assert!(matches!(
        other.attach_frame("extra", flange, Isometry3::identity()),
        Err(ModelError::ForeignFrameId { .. })
    ));
    let other_flange = other.frame_id("flange").unwrap();
    let mut clone = model.clone();
    let extra = clone
        .attach_frame("extra", flange, Isometry3::identity())
        .unwrap();
    assert!(clone.frame_name(flange).is_ok());
    // The same frame asked for after the attach is the same id.
    assert_eq!(clone.frame_id("flange").unwrap(), flange);
    assert_ne!(other_flange, flange);
    assert!(matches!(
        model.frame_name(extra),
        Err(ModelError::ForeignFrameId { .. })
    ));
    let state = KinematicState::new(Arc::new(model));
    for foreign in [other_flange, extra] {
        assert!(matches!(
            state.frame_pose(foreign),
            Err(ModelError::ForeignFrameId { .. })
        ));
    }
    assert!(state.frame_pose(flange).is_ok());
    let mut jac = Mat::zeros(6, 5);
    assert!(matches!(
        state.frame_jacobian_into(flange, JacobianFrame::WorldAligned, jac.as_mut()),
        Err(ModelError::OutputShape { .. })
    ));
}

#[test]
fn model_exposes_names_and_limits_in_order() {
    let model = common::vs050();
    assert_eq!(model.dof(), 6);
    let names: Vec<_> = model.joint_names().collect();
    assert_eq!(
        names,
        [
            "joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6"
        ]
    );
    approx::assert_abs_diff_eq!(model.upper_limits()[2], 2.635447171);
    approx::assert_abs_diff_eq!(model.lower_limits()[3], -4.71238898);
    approx::assert_abs_diff_eq!(
        model.velocity_limits()[5],
        3.926990817 * 1.6,
        epsilon = 1e-9
    );
    assert_eq!(model.frame_name(model.tip().unwrap()).unwrap(), "flange");
    assert_eq!(model.frame_name(model.base()).unwrap(), "world");
}

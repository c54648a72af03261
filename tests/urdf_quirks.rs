//! URDFs as found in the wild: what urdfdom and Pinocchio load, hqp loads,
//! with the specified warning; what they refuse is a typed error naming the
//! element.
//!
//! The reference for urdfdom's and Pinocchio's behaviour is
//! `tree-kinematics.md` §1-3 and §8 (shared with the team). One test per
//! quirk, each on a small hand-written URDF.

use std::sync::Arc;

use faer::Mat;
use hqp::constraints::JointVelocityLimit;
use hqp::model::{
    JacobianFrame, KinematicState, MimicJoints, Model, ModelError, ModelWarning, UrdfOptions,
};
use nalgebra::{Isometry3, UnitQuaternion};

/// A `<robot>` with a `base` link, the links `links` and the rest of the
/// body `body`.
fn robot_with(attrs: &str, links: &[&str], body: &str) -> String {
    let mut xml = format!("<robot {attrs}>\n<link name=\"base\"/>\n");
    for l in links {
        xml.push_str(&format!("<link name=\"{l}\"/>\n"));
    }
    xml.push_str(body);
    xml.push_str("\n</robot>\n");
    xml
}

fn robot(links: &[&str], body: &str) -> String {
    robot_with("name=\"r\"", links, body)
}

/// A revolute joint with a complete limit and `extra` children.
fn revolute(name: &str, parent: &str, child: &str, extra: &str) -> String {
    format!(
        "<joint name=\"{name}\" type=\"revolute\">\n  <parent link=\"{parent}\"/>\n  \
         <child link=\"{child}\"/>\n  <axis xyz=\"0 0 1\"/>\n  \
         <limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/>\n  {extra}\n</joint>\n"
    )
}

/// base -> j1 (revolute) -> a, with `link_a` as the body of link `a`.
fn one_joint_with_link(link_a: &str) -> String {
    format!(
        "<robot name=\"r\">\n<link name=\"base\"/>\n<link name=\"a\">{link_a}</link>\n{}</robot>\n",
        revolute("j1", "base", "a", "")
    )
}

fn load(xml: &str) -> Model {
    Model::from_urdf_str(xml).unwrap_or_else(|e| panic!("must load: {e}\n{xml}"))
}

fn err(xml: &str) -> ModelError {
    Model::from_urdf_str(xml).expect_err("must be rejected")
}

/// 1-based line of the `nth` (0-based) occurrence of `needle`.
fn line_of(xml: &str, needle: &str, nth: usize) -> usize {
    let (offset, _) = xml
        .match_indices(needle)
        .nth(nth)
        .unwrap_or_else(|| panic!("`{needle}` #{nth} not in the text"));
    xml[..offset].matches('\n').count() + 1
}

fn pose(model: &Model, frame: &str) -> Isometry3<f64> {
    let id = model.frame_id(frame).unwrap();
    let state = KinematicState::new(Arc::new(model.clone()));
    *state.frame_pose(id).unwrap()
}

fn assert_invalid_element(e: &ModelError, expected_element: &str, reason_has: &str) {
    match e {
        ModelError::InvalidElement {
            element,
            line,
            reason,
        } => {
            assert_eq!(element, expected_element, "{e}");
            assert!(line.is_some(), "no line: {e:?}");
            assert!(reason.contains(reason_has), "reason `{reason}`");
        }
        other => panic!("expected InvalidElement, got {other:?}"),
    }
    assert!(e.to_string().contains(expected_element), "{e}");
}

// ---------------------------------------------------------------- visuals

#[test]
fn texture_without_filename_loads_without_warnings() {
    let model = load(&one_joint_with_link(
        r#"<visual><geometry><box size="1 1 1"/></geometry>
           <material name="grey"><color rgba="0.5 0.5 0.5 1"/><texture/></material></visual>"#,
    ));
    assert_eq!(model.nv(), 1);
    assert_eq!(model.warnings(), &[]);
}

#[test]
fn odd_visuals_load() {
    for link_a in [
        "<visual/>",
        r#"<visual><origin xyz="0 0 1"/></visual>"#,
        r#"<visual><geometry><sphere radius="1"/></geometry>
           <material name="a"/><material name="b"><color rgba="1 0 0 1"/></material></visual>"#,
        r#"<visual><geometry><teapot size="3"/></geometry></visual>"#,
    ] {
        let model = load(&one_joint_with_link(link_a));
        assert_eq!(model.nv(), 1, "{link_a}");
        assert_eq!(model.warnings(), &[], "{link_a}");
    }
    // A collision the distance shapes cannot use loads too, with a warning
    // (collisions are read for distance constraints; visuals are not).
    let model = load(&one_joint_with_link(
        r#"<visual><geometry/></visual><collision><geometry><blob/></geometry></collision>"#,
    ));
    assert_eq!(model.nv(), 1);
    assert_eq!(model.collisions().count(), 0);
    assert!(
        matches!(
            model.warnings(),
            [hqp::model::ModelWarning::CollisionSkipped { reason, .. }] if reason.contains("<blob>")
        ),
        "{:?}",
        model.warnings()
    );
}

// ------------------------------------------------------ unknown elements

#[test]
fn gazebo_transmission_unknown_elements_comments_and_doctype_load() {
    let joint = revolute(
        "j1",
        "base",
        "a",
        r#"<calibration rising="0.1"/>
  <dynamics damping="0.7" friction="0.1"/>
  <safety_controller k_velocity="10" soft_lower_limit="-0.9" soft_upper_limit="0.9"/>
  <foo:bar baz="1"/>
  <!-- a comment inside a joint -->"#,
    );
    let xml = format!(
        r#"<?xml version="1.0" encoding="utf-8"?>
<!DOCTYPE robot>
<!-- generated by hand -->
<robot name="r">
  <link name="base"/>
  <link name="a"/>
  <gazebo><sensor:camera name="x"><sensor:image width="640"/></sensor:camera></gazebo>
  <gazebo reference="a"><material>Gazebo/Grey</material></gazebo>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type>
    <joint name="j1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m1"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <calibration/>
  <foo:bar/>
  <material name="blue"><color rgba="0 0 1 1"/></material>
  {joint}
</robot>
"#
    );
    let model = load(&xml);
    assert_eq!(model.nv(), 1);
    assert_eq!(model.joint_names().collect::<Vec<_>>(), ["j1"]);
    assert_eq!(model.warnings(), &[]);
}

/// urdfdom refuses a `<dynamics/>` with neither `damping` nor `friction`
/// (tree-kinematics.md §2 and trap 13), and a `<safety_controller>` without
/// `k_velocity`. Kinematics reads neither, so hqp loads both: more tolerant
/// than urdfdom, on purpose.
#[test]
fn bare_dynamics_and_safety_controller_load() {
    for extra in ["<dynamics/>", "<safety_controller/>"] {
        let xml = robot(&["a"], &revolute("j1", "base", "a", extra));
        assert_eq!(load(&xml).nv(), 1, "{extra}");
    }
}

// --------------------------------------------------------------- limits

#[test]
fn zero_velocity_is_a_limit_not_given() {
    let xml = robot(
        &["a"],
        r#"<joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
  <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="0"/></joint>"#,
    );
    let model = load(&xml);
    assert_eq!(model.nv(), 1);
    let j = model.joint("j1").unwrap();
    assert_eq!(j.velocity, None);
    assert_eq!((j.lower, j.upper), (-1.0, 1.0));
    assert_eq!(
        model.warnings(),
        &[ModelWarning::VelocityLimitNotGiven { joint: "j1".into() }]
    );
    let e = JointVelocityLimit::from_model(&model).unwrap_err();
    assert!(
        matches!(&e, ModelError::MissingVelocityLimits { joints } if joints == "j1"),
        "{e:?}"
    );
    assert!(e.to_string().contains("j1"), "{e}");
    let explicit = JointVelocityLimit::new(&[2.0]).unwrap();
    assert_eq!(explicit.max(), &[2.0]);
}

#[test]
fn all_zero_limit_loads_locked() {
    let xml = robot(
        &["a"],
        r#"<joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
  <axis xyz="0 0 1"/><limit lower="0" upper="0" effort="0" velocity="0"/></joint>"#,
    );
    let model = load(&xml);
    assert_eq!(model.nv(), 1);
    let j = model.joint("j1").unwrap();
    assert_eq!((j.lower, j.upper, j.velocity), (0.0, 0.0, None));
    assert_eq!(
        model.warnings(),
        &[
            ModelWarning::ZeroRangeLimits { joint: "j1".into() },
            ModelWarning::VelocityLimitNotGiven { joint: "j1".into() },
        ]
    );
}

#[test]
fn limit_without_lower_and_upper_is_zero_zero() {
    let xml = robot(
        &["a"],
        r#"<joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
  <axis xyz="0 0 1"/><limit effort="10" velocity="2"/></joint>"#,
    );
    let model = load(&xml);
    let j = model.joint("j1").unwrap();
    assert_eq!((j.lower, j.upper, j.velocity), (0.0, 0.0, Some(2.0)));
    assert_eq!(
        model.warnings(),
        &[ModelWarning::ZeroRangeLimits { joint: "j1".into() }]
    );
}

#[test]
fn continuous_without_limit_is_unbounded() {
    let xml = robot(
        &["a"],
        r#"<joint name="j1" type="continuous"><parent link="base"/><child link="a"/>
  <axis xyz="0 0 1"/></joint>"#,
    );
    let model = load(&xml);
    assert_eq!(model.nv(), 1);
    let j = model.joint("j1").unwrap();
    assert_eq!((j.lower, j.upper), (f64::NEG_INFINITY, f64::INFINITY));
    assert_eq!(j.velocity, None);
    assert_eq!(
        model.warnings(),
        &[ModelWarning::VelocityLimitNotGiven { joint: "j1".into() }]
    );
}

// ----------------------------------------------------------------- axis

#[test]
fn axis_without_xyz_is_zero_and_the_joint_never_moves() {
    let xml = robot(
        &["a", "b"],
        r#"<joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
  <origin xyz="0 0 0.5"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
<joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
  <origin xyz="0.3 0 0"/><axis/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#,
    );
    let model = load(&xml);
    assert_eq!(model.nv(), 2, "the dead joint keeps its entries of q and v");
    assert_eq!(model.nq(), 2);
    let j2 = model.joint("j2").unwrap();
    assert_eq!(j2.axis, nalgebra::Vector3::zeros());
    assert_eq!(j2.v_range(), 1..2);
    assert_eq!(
        model.warnings(),
        &[ModelWarning::ZeroAxis { joint: "j2".into() }]
    );

    let model = Arc::new(model);
    let mut state = KinematicState::new(model.clone());
    state.update(&[0.4, -0.7]).unwrap();
    let mut jac = Mat::zeros(6, 2);
    let b = model.frame_id("b").unwrap();
    state
        .frame_jacobian_into(b, JacobianFrame::WorldAligned, jac.as_mut())
        .unwrap();
    for r in 0..6 {
        assert_eq!(jac[(r, 1)], 0.0, "row {r} of the dead joint's column");
    }
    assert!((0..6).any(|r| jac[(r, 0)] != 0.0), "j1 moves b");
}

#[test]
fn absent_axis_is_x() {
    let xml = robot(
        &["a"],
        r#"<joint name="j1" type="prismatic"><parent link="base"/><child link="a"/>
  <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#,
    );
    let model = load(&xml);
    assert_eq!(model.joint("j1").unwrap().axis, nalgebra::Vector3::x());
    assert_eq!(model.warnings(), &[]);
}

// -------------------------------------------------------------- origins

#[test]
fn repeated_origin_keeps_the_first() {
    let xml = robot(
        &["a"],
        r#"<joint name="j1" type="fixed"><parent link="base"/><child link="a"/>
  <origin xyz="1 2 3"/>
  <origin xyz="7 7 7"/>
</joint>"#,
    );
    let model = load(&xml);
    assert_eq!(model.nv(), 0);
    let p = pose(&model, "a").translation.vector;
    assert_eq!([p.x, p.y, p.z], [1.0, 2.0, 3.0]);
    assert_eq!(
        model.warnings(),
        &[ModelWarning::RepeatedElement {
            element: "<origin> of joint `j1`".into(),
            line: line_of(&xml, "<origin", 1),
        }]
    );
}

fn quat_robot(version: &str, origin: &str) -> String {
    robot_with(
        &format!("name=\"r\" version=\"{version}\""),
        &["a"],
        &format!(
            "<joint name=\"j1\" type=\"fixed\"><parent link=\"base\"/><child link=\"a\"/>\n  \
             {origin}\n</joint>"
        ),
    )
}

#[test]
fn quaternion_is_honoured_in_version_1_1() {
    let (roll, pitch, yaw) = (0.3, -0.2, 1.1);
    let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    let (x, y, z, w) = (q.i, q.j, q.k, q.w);
    let with_quat = load(&quat_robot(
        "1.1",
        &format!(r#"<origin xyz="0.1 0.2 0.3" quat_xyzw="{x} {y} {z} {w}"/>"#),
    ));
    let with_rpy = load(&quat_robot(
        "1.1",
        &format!(r#"<origin xyz="0.1 0.2 0.3" rpy="{roll} {pitch} {yaw}"/>"#),
    ));
    assert_eq!(with_quat.warnings(), &[]);
    let (a, b) = (pose(&with_quat, "a"), pose(&with_rpy, "a"));
    assert!(
        a.rotation.angle_to(&b.rotation) < 1e-12,
        "{a:?} against {b:?}"
    );
    assert!((a.translation.vector - b.translation.vector).norm() < 1e-15);
    assert!(a.rotation.angle() > 0.5, "the rotation is not the identity");

    // A non-unit quaternion is normalised (urdfdom 1.1).
    let scaled = load(&quat_robot(
        "1.1",
        &format!(
            r#"<origin xyz="0.1 0.2 0.3" quat_xyzw="{} {} {} {}"/>"#,
            2.0 * x,
            2.0 * y,
            2.0 * z,
            2.0 * w
        ),
    ));
    assert!(pose(&scaled, "a").rotation.angle_to(&b.rotation) < 1e-12);
}

#[test]
fn quaternion_is_ignored_in_version_1_0() {
    let xml = quat_robot("1.0", r#"<origin xyz="0 0 1" quat_xyzw="0 0 1 0"/>"#);
    let model = load(&xml);
    assert_eq!(pose(&model, "a").rotation, UnitQuaternion::identity());
    assert_eq!(
        model.warnings(),
        &[ModelWarning::QuaternionIgnored {
            joint: "j1".into(),
            line: line_of(&xml, "<origin", 0),
        }]
    );
}

#[test]
fn rpy_and_quaternion_together_are_refused() {
    let xml = quat_robot("1.1", r#"<origin rpy="0 0 1" quat_xyzw="0 0 0 1"/>"#);
    let e = err(&xml);
    assert_invalid_element(&e, "<origin> of joint `j1`", "quat_xyzw");
    assert!(
        matches!(e, ModelError::InvalidElement { line: Some(l), .. } if l == line_of(&xml, "<origin", 0))
    );
}

#[test]
fn unknown_versions_are_refused() {
    for version in ["2.0", "abc", "1.3", "1", ""] {
        let e = err(&quat_robot(version, "<origin/>"));
        assert!(
            matches!(&e, ModelError::UnsupportedVersion { version: v } if v == version),
            "{version}: {e:?}"
        );
        assert!(e.to_string().contains(&format!("`{version}`")), "{e}");
    }
    for version in ["1.0", "1.1", "1.2"] {
        load(&quat_robot(version, "<origin/>"));
    }
}

// ---------------------------------------------------------------- robot

/// urdfdom refuses a `<robot>` without `name` ("No name given",
/// tree-kinematics.md §2); kinematics does not need it, so hqp loads it
/// with a warning.
#[test]
fn robot_without_name_loads_with_a_warning() {
    let xml = robot_with("", &["a"], &revolute("j1", "base", "a", ""));
    let model = load(&xml);
    assert_eq!(model.nv(), 1);
    assert_eq!(model.name(), "");
    assert_eq!(model.warnings(), &[ModelWarning::MissingRobotName]);
}

#[test]
fn robot_without_links_is_empty() {
    for xml in [
        "<robot/>",
        r#"<robot name="r"></robot>"#,
        r#"<robot name="r"><joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint></robot>"#,
    ] {
        let e = err(xml);
        assert!(matches!(e, ModelError::EmptyRobot), "{xml}: {e:?}");
        assert!(e.to_string().contains("no links"), "{e}");
    }
}

#[test]
fn no_robot_element() {
    let e = err(r#"<model name="m"><link name="a"/></model>"#);
    assert!(
        matches!(&e, ModelError::NoRobotElement { found } if found == "model"),
        "{e:?}"
    );
    assert!(e.to_string().contains("`model`"), "{e}");
    let e = err("<model/>");
    assert!(matches!(&e, ModelError::NoRobotElement { found } if found == "model"));
    let e = err("this is a robot, honestly");
    assert!(
        matches!(&e, ModelError::NoRobotElement { found } if found.is_empty()),
        "{e:?}"
    );
}

// --------------------------------------------------------------- joints

#[test]
fn unknown_joint_type_is_an_invalid_joint() {
    let xml = robot(
        &["a"],
        r#"<joint name="j1" type="ball"><parent link="base"/><child link="a"/></joint>"#,
    );
    let e = err(&xml);
    match &e {
        ModelError::InvalidElement {
            element,
            line,
            reason,
        } => {
            assert!(element.starts_with("<joint>"), "{element}");
            assert_eq!(*line, Some(line_of(&xml, "<joint", 0)));
            assert!(reason.contains("`ball`"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
}

/// The message should name the joint, as urdfdom's does ("Joint [j1] has no
/// known type [ball]").
#[test]
fn unknown_joint_type_error_names_the_joint() {
    let xml = robot(
        &["a"],
        r#"<joint name="j1" type="ball"><parent link="base"/><child link="a"/></joint>"#,
    );
    let e = err(&xml);
    assert!(e.to_string().contains("j1"), "{e}");
}

#[test]
fn joint_without_parent_or_child_is_invalid() {
    for (body, missing) in [
        (
            r#"<joint name="j1" type="fixed"><child link="a"/></joint>"#,
            "parent",
        ),
        (
            r#"<joint name="j1" type="fixed"><parent link="base"/></joint>"#,
            "child",
        ),
        (r#"<joint name="j1" type="fixed"/>"#, "parent"),
        (
            r#"<joint name="j1" type="fixed"><parent/><child link="a"/></joint>"#,
            "link",
        ),
    ] {
        let xml = robot(&["a"], body);
        let e = err(&xml);
        match &e {
            ModelError::InvalidElement {
                element,
                line,
                reason,
            } => {
                assert!(element.contains("`j1`"), "{body}: {element}");
                assert!(line.is_some());
                assert!(reason.contains(missing), "{body}: {reason}");
            }
            other => panic!("{body}: {other:?}"),
        }
        assert!(e.to_string().contains("j1"), "{e}");
    }
}

#[test]
fn joint_naming_a_missing_link_is_an_invalid_element() {
    let xml = robot(&["a"], &revolute("j1", "base", "ghost", ""));
    let e = err(&xml);
    match &e {
        ModelError::InvalidElement {
            element,
            line,
            reason,
        } => {
            assert_eq!(element, "<joint> `j1`");
            assert!(line.is_some());
            assert!(
                reason.contains("`ghost`") && reason.contains("links are: base, a"),
                "{reason}"
            );
        }
        other => panic!("{other:?}"),
    }
}

// ---------------------------------------------------------------- mimic

#[test]
fn mimic_without_joint_attribute_is_invalid() {
    let xml = robot(
        &["a", "b"],
        &(revolute("j1", "base", "a", "")
            + &revolute("j2", "a", "b", r#"<mimic multiplier="2"/>"#)),
    );
    let e = err(&xml);
    assert_invalid_element(&e, "<mimic> of joint `j2`", "`joint`");
}

#[test]
fn mimic_of_a_missing_joint() {
    let xml = robot(
        &["a", "b"],
        &(revolute("j1", "base", "a", "")
            + &revolute("j2", "a", "b", r#"<mimic joint="nobody"/>"#)),
    );
    let e = err(&xml);
    assert!(
        matches!(&e, ModelError::Mimic { joint, leader, .. } if joint == "j2" && leader == "nobody"),
        "{e:?}"
    );
    assert!(e.to_string().contains("nobody"), "{e}");

    let options = UrdfOptions::new().with_mimic(MimicJoints::Independent);
    let model = Model::from_urdf_str_with_options(&xml, &options).unwrap();
    assert_eq!(model.nv(), 2);
    assert!(model.joint("j2").unwrap().mimic.is_none());
    assert_eq!(model.warnings(), &[]);
}

// -------------------------------------------------------------- numbers

#[test]
fn junk_and_short_vectors_name_the_attribute() {
    for (origin, reason) in [
        (r#"<origin xyz="1 abc 2"/>"#, "`xyz`: `abc` is not a number"),
        (
            r#"<origin xyz="1 abc 2 3"/>"#,
            "`xyz`: `abc` is not a number",
        ),
        (r#"<origin xyz="1 2"/>"#, "`xyz` has 2 numbers, expected 3"),
        (r#"<origin xyz="1,2,3"/>"#, "`xyz`"),
        (
            r#"<origin rpy="0 0 0 0"/>"#,
            "`rpy` has 4 numbers, expected 3",
        ),
    ] {
        let xml = robot(
            &["a"],
            &format!(
                "<joint name=\"j1\" type=\"fixed\"><parent link=\"base\"/><child link=\"a\"/>\n  {origin}</joint>"
            ),
        );
        let e = err(&xml);
        assert_invalid_element(&e, "<origin> of joint `j1`", reason);
        assert!(
            matches!(e, ModelError::InvalidElement { line: Some(l), .. } if l == line_of(&xml, "<origin", 0))
        );
    }
    let xml = robot(
        &["a"],
        r#"<joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
  <axis xyz="0 0 1"/><limit lower="-1 1" upper="1" effort="1" velocity="1"/></joint>"#,
    );
    assert_invalid_element(&err(&xml), "<limit> of joint `j1`", "`lower`");
}

// ---------------------------------------------------------------- order

#[test]
fn siblings_come_in_byte_wise_name_order_depth_first() {
    let xml = robot(
        &["torso", "lz", "la", "lm"],
        &[
            revolute("t", "base", "torso", ""),
            revolute("z", "torso", "lz", ""),
            revolute("a", "torso", "la", ""),
            revolute("m", "la", "lm", ""),
        ]
        .concat(),
    );
    let model = load(&xml);
    assert_eq!(
        model.joint_names().collect::<Vec<_>>(),
        ["t", "a", "m", "z"]
    );
    let v: Vec<_> = model.joints().iter().map(|j| j.v_range().start).collect();
    assert_eq!(v, [0, 1, 2, 3]);

    let xml = robot(
        &["l9", "l10", "l1"],
        &[
            revolute("j9", "base", "l9", ""),
            revolute("j10", "base", "l10", ""),
            revolute("J1", "base", "l1", ""),
        ]
        .concat(),
    );
    let model = load(&xml);
    assert_eq!(model.joint_names().collect::<Vec<_>>(), ["J1", "j10", "j9"]);
}

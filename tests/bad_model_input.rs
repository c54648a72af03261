//! Bad model input, third round (issue 25): bounded reads of the URDF file
//! (a FIFO, `/dev/zero`), load time linear in links, reversed limits,
//! `integrate`/`difference` finite in and finite out, and mimic followers'
//! limits folded into their leaders, bad `<inertial>` elements (negative,
//! non-finite or missing masses, bad origins: skipped with a warning) and
//! massless models (no centre of mass: a typed error). Each case returns a typed error, a
//! typed warning or a model that keeps its documented guarantee.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use hqp::model::{MimicJoints, Model, ModelError, ModelWarning, RootJoint, UrdfOptions};

/// A serial chain of `n` revolute joints, each link with a collision
/// sphere (the collision pass was the quadratic part).
fn chain(n: usize) -> String {
    let mut s = String::with_capacity(n * 420);
    s.push_str("<robot name=\"chain\">\n<link name=\"l0\"/>\n");
    for i in 1..=n {
        s.push_str(&format!(
            "<link name=\"l{i}\"><collision><geometry><sphere radius=\"0.01\"/></geometry></collision></link>\n\
             <joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{p}\"/><child link=\"l{i}\"/>\
             <origin xyz=\"0 0 1e-4\"/><axis xyz=\"0 0 1\"/>\
             <limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>\n",
            p = i - 1
        ));
    }
    s.push_str("</robot>\n");
    s
}

/// Runs `f` on a thread and fails the test if it has not returned within
/// `limit` (a hang becomes a failure, not a stuck test run).
fn within<T: Send + 'static>(limit: Duration, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(limit)
        .unwrap_or_else(|_| panic!("did not return within {limit:?}"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hqp-bad-model-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A FIFO made with `mkfifo(1)` (the crate has no libc dependency).
fn fifo(dir: &Path) -> PathBuf {
    let path = dir.join("robot.urdf");
    let status = std::process::Command::new("mkfifo")
        .arg(&path)
        .status()
        .expect("mkfifo(1) is needed for this test");
    assert!(status.success(), "mkfifo failed");
    path
}

// ------------------------------------------------------------ bounded reads

#[test]
fn dev_zero_as_urdf_is_refused_as_not_a_file() {
    let e = within(Duration::from_secs(30), || {
        Model::from_urdf_file("/dev/zero").unwrap_err()
    });
    assert!(
        matches!(
            e,
            ModelError::NotAFile {
                kind: "character device",
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("/dev/zero"), "{e}");
}

#[test]
fn a_fifo_as_urdf_is_refused_without_blocking() {
    let dir = temp_dir("fifo");
    let path = fifo(&dir);
    let e = within(Duration::from_secs(30), move || {
        Model::from_urdf_file(&path).unwrap_err()
    });
    assert!(
        matches!(e, ModelError::NotAFile { kind: "FIFO", .. }),
        "{e:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_directory_as_urdf_is_refused_as_not_a_file() {
    let e = Model::from_urdf_file(std::env::temp_dir()).unwrap_err();
    assert!(
        matches!(
            e,
            ModelError::NotAFile {
                kind: "directory",
                ..
            }
        ),
        "{e:?}"
    );
}

/// A sparse file one byte past the cap: refused with the path named, after
/// reading at most the cap (the reader stops there whatever the size).
#[test]
fn a_urdf_file_past_the_cap_is_refused_with_its_path() {
    let dir = temp_dir("large");
    let path = dir.join("huge.urdf");
    let file = std::fs::File::create(&path).unwrap();
    file.set_len(hqp::model::MAX_URDF_BYTES as u64 + 1).unwrap();
    drop(file);
    let e = Model::from_urdf_file(&path).unwrap_err();
    assert!(
        matches!(e, ModelError::FileTooLarge { max, .. } if max == hqp::model::MAX_URDF_BYTES),
        "{e:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_regular_urdf_file_still_loads() {
    let dir = temp_dir("regular");
    let path = dir.join("chain.urdf");
    std::fs::write(&path, chain(3)).unwrap();
    let model = Model::from_urdf_file(&path).unwrap();
    assert_eq!(model.nq(), 3);
    std::fs::remove_dir_all(&dir).unwrap();
}

// ------------------------------------------------------------ load time

/// Loading is linear in links: 100k links take about four times what 25k
/// take (a quadratic pass takes 16 times). The smaller size is timed
/// twice and the faster run kept, so a busy machine does not inflate it.
/// The absolute bound is generous (a debug build on a loaded 2-core host).
#[test]
fn load_time_grows_linearly_up_to_100k_links() {
    let (small, large) = (25_000, 100_000);
    let (text_small, text_large) = (chain(small), chain(large));
    let time = |text: &str, n: usize| {
        let start = Instant::now();
        let model = Model::from_urdf_str(text).unwrap();
        let elapsed = start.elapsed().as_secs_f64();
        assert_eq!(model.nq(), n);
        assert_eq!(model.collisions().count(), n);
        elapsed
    };
    let t_small = time(&text_small, small).min(time(&text_small, small));
    let t_large = time(&text_large, large);
    let ratio = t_large / t_small;
    println!(
        "load: {small} links {t_small:.3} s, {large} links {t_large:.3} s, ratio {ratio:.1} (linear 4, quadratic 16)"
    );
    assert!(t_large < 120.0, "100k links took {t_large:.1} s");
    assert!(
        ratio < 10.0,
        "load time grows faster than linearly: {small} links {t_small:.3} s, {large} links {t_large:.3} s"
    );
}

// ------------------------------------------------------------ reversed limits

/// The pan joint of a Pioneer base in a public collection: lower 2.775 >
/// upper -2.775. urdfdom and Pinocchio load it; so does this reader, as the
/// range the numbers span, with a warning that says so.
#[test]
fn reversed_limits_load_as_their_span_with_a_warning() {
    let xml = r#"<robot name="pioneer">
  <link name="base_link"/><link name="pan"/>
  <joint name="pan_joint" type="revolute">
    <parent link="base_link"/><child link="pan"/><axis xyz="0 0 1"/>
    <limit lower="2.775" upper="-2.775" effort="1" velocity="1"/>
  </joint>
</robot>"#;
    let model = Model::from_urdf_str(xml).unwrap();
    let joint = &model.joints()[0];
    assert_eq!((joint.lower, joint.upper), (-2.775, 2.775));
    assert_eq!(
        model.warnings(),
        &[ModelWarning::ReversedLimits {
            joint: "pan_joint".into(),
            lower: -2.775,
            upper: 2.775
        }]
    );
    let text = model.warnings()[0].to_string();
    assert!(
        text.contains("pan_joint") && text.contains("[-2.775, 2.775]"),
        "{text}"
    );
    model.check_configuration(&[0.0]).unwrap();
    model.check_configuration(&[2.0]).unwrap();
    assert!(model.check_configuration(&[3.0]).is_err());
}

// ------------------------------------------------------------ integrate

fn free_flyer_model() -> Model {
    Model::from_urdf_str_with_options(
        r#"<robot name="b"><link name="body"/></robot>"#,
        &UrdfOptions::new().with_root_joint(RootJoint::FreeFlyer),
    )
    .unwrap()
}

fn planar_model() -> Model {
    Model::from_urdf_str_with_options(
        r#"<robot name="b"><link name="body"/></robot>"#,
        &UrdfOptions::new().with_root_joint(RootJoint::Planar),
    )
    .unwrap()
}

fn assert_finite_or_typed(result: Result<(), ModelError>, out: &[f64], what: &str) {
    match result {
        Ok(()) => assert!(out.iter().all(|x| x.is_finite()), "{what}: Ok with {out:?}"),
        Err(ModelError::NonFiniteResult { .. }) => {}
        Err(e) => panic!("{what}: unexpected error {e:?}"),
    }
}

/// Finite angular velocities whose squared norm overflows (1e154 to 1e300
/// rad/s) give a finite position and a unit quaternion.
#[test]
fn integrate_a_huge_finite_angular_velocity_stays_finite() {
    let model = free_flyer_model();
    let q = model.neutral();
    for w in [1e154, 1e160, 1e200, 1e300, f64::MAX] {
        let v = [1.0, 2.0, 3.0, w, -w, 0.5 * w];
        let mut out = vec![0.0; 7];
        model.integrate(&q, &v, 1.0, &mut out).unwrap();
        assert!(out.iter().all(|x| x.is_finite()), "w = {w}: {out:?}");
        let norm = (out[3..7].iter().map(|x| x * x).sum::<f64>()).sqrt();
        assert!(
            (norm - 1.0).abs() < 1e-12,
            "w = {w}: quaternion norm {norm}"
        );
        // |V| <= 3 for any rotation: the step stays within |lin| * 3 of q.
        let step = (out[0].powi(2) + out[1].powi(2) + out[2].powi(2)).sqrt();
        assert!(step <= 3.0 * 14f64.sqrt(), "w = {w}: moved {step} m");
    }
}

/// 1e300 everywhere: finite out, or a typed error (the position cannot
/// overflow here, so it is finite).
#[test]
fn integrate_1e300_everywhere_is_finite_or_a_typed_error() {
    let model = free_flyer_model();
    let mut q = model.neutral();
    q[..3].copy_from_slice(&[1e300, 1e300, 1e300]);
    let v = [1e300; 6];
    for dt in [1e-3, 1.0, 1e8] {
        let mut out = vec![0.0; 7];
        let r = model.integrate(&q, &v, dt, &mut out);
        assert_finite_or_typed(r, &out, &format!("dt {dt}"));
    }
    let mut out = vec![0.0; 7];
    assert!(model.integrate(&q, &v, 1e-3, &mut out).is_ok());
}

/// A step that overflows f64 is a typed error naming the entry, not `Ok`
/// with an infinity.
#[test]
fn integrate_past_f64_max_is_a_typed_error() {
    let model = free_flyer_model();
    let mut q = model.neutral();
    q[0] = f64::MAX;
    let v = [f64::MAX, 0.0, 0.0, 0.0, 0.0, 0.0];
    let mut out = vec![0.0; 7];
    let e = model.integrate(&q, &v, 1.0, &mut out).unwrap_err();
    assert!(
        matches!(
            e,
            ModelError::NonFiniteResult {
                operation: "integrate",
                index: 0
            }
        ),
        "{e:?}"
    );
    let planar = planar_model();
    let mut out = vec![0.0; 3];
    let e = planar
        .integrate(&[0.0, 0.0, f64::MAX], &[0.0, 0.0, f64::MAX], 1.0, &mut out)
        .unwrap_err();
    assert!(
        matches!(e, ModelError::NonFiniteResult { index: 2, .. }),
        "{e:?}"
    );
    let chain = Model::from_urdf_str(&chain(1)).unwrap();
    let mut out = vec![0.0; 1];
    let e = chain
        .integrate(&[1e308], &[1e308], 10.0, &mut out)
        .unwrap_err();
    assert!(
        matches!(e, ModelError::NonFiniteResult { index: 0, .. }),
        "{e:?}"
    );
}

/// A difference that overflows (positions 1e308 m either side) is a typed
/// error; large but representable ones are finite.
#[test]
fn difference_is_finite_or_a_typed_error() {
    let model = free_flyer_model();
    let mut q0 = model.neutral();
    let mut q1 = model.neutral();
    q0[0] = -1e308;
    q1[0] = 1e308;
    let mut out = vec![0.0; 6];
    let e = model.difference(&q0, &q1, &mut out).unwrap_err();
    assert!(
        matches!(
            e,
            ModelError::NonFiniteResult {
                operation: "difference",
                ..
            }
        ),
        "{e:?}"
    );
    q0[0] = -1e300;
    q1[0] = 1e300;
    q1[3..7].copy_from_slice(&[0.0, 0.0, 1.0, 0.0]);
    model.difference(&q0, &q1, &mut out).unwrap();
    assert!(out.iter().all(|x| x.is_finite()), "{out:?}");
    let planar = planar_model();
    let mut out = vec![0.0; 3];
    let r = planar.difference(&[-1e308, 0.0, 0.0], &[1e308, 0.0, 3.0], &mut out);
    assert!(
        matches!(r, Err(ModelError::NonFiniteResult { .. })),
        "{r:?} {out:?}"
    );
}

/// Ordinary steps are unchanged by the overflow-safe formulas:
/// `difference(q, integrate(q, v, 1)) = v` for rotations up to a few turns.
#[test]
fn integrate_and_difference_still_invert_each_other() {
    let model = free_flyer_model();
    let mut q = model.neutral();
    q[..3].copy_from_slice(&[0.3, -0.2, 1.0]);
    for w in [0.0, 1e-6, 1e-3, 0.5, 2.0, 3.0] {
        let v = [0.1, -0.4, 0.25, 0.6 * w, 0.0, -0.8 * w];
        let mut q1 = vec![0.0; 7];
        model.integrate(&q, &v, 1.0, &mut q1).unwrap();
        let mut back = vec![0.0; 6];
        model.difference(&q, &q1, &mut back).unwrap();
        for (a, b) in v.iter().zip(&back) {
            assert!((a - b).abs() < 1e-9, "w {w}: {v:?} vs {back:?}");
        }
    }
}

// ------------------------------------------------------------ mimic limits

/// A gripper: finger `f` (prismatic, +-0.01 m, 0.05 m/s) follows `lead`
/// (revolute, +-1 rad, 1 rad/s) with multiplier and offset given.
fn gripper(multiplier: f64, offset: f64, follower_limits: (f64, f64)) -> String {
    format!(
        r#"<robot name="g">
  <link name="base"/><link name="a"/><link name="b"/>
  <joint name="lead" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="f" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/>
    <limit lower="{}" upper="{}" effort="1" velocity="0.05"/>
    <mimic joint="lead" multiplier="{multiplier}" offset="{offset}"/></joint>
</robot>"#,
        follower_limits.0, follower_limits.1
    )
}

fn joint<'a>(model: &'a Model, name: &str) -> &'a hqp::model::Joint {
    model.joints().iter().find(|j| j.name == name).unwrap()
}

/// The follower's +-0.01 m bounds the leader to +-0.01 / 0.1 = +-0.1 rad
/// (multiplier 0.1), and its 0.05 m/s to 0.5 rad/s; the position and
/// velocity limits built from the model then keep the finger in range.
#[test]
fn a_followers_limits_bound_its_leader() {
    let model = Model::from_urdf_str(&gripper(0.1, 0.0, (-0.01, 0.01))).unwrap();
    assert_eq!(model.nq(), 1);
    let lead = joint(&model, "lead");
    assert!((lead.lower + 0.1).abs() < 1e-15 && (lead.upper - 0.1).abs() < 1e-15);
    assert!((lead.velocity.unwrap() - 0.5).abs() < 1e-15);
    // What the position and velocity limits are built from.
    assert_eq!(model.lower_limits(), vec![lead.lower]);
    assert_eq!(model.upper_limits(), vec![lead.upper]);
    assert_eq!(model.velocity_limits(), vec![lead.velocity.unwrap()]);
    // The follower keeps its limits: check_configuration refuses a leader
    // value that would push it out.
    let f = joint(&model, "f");
    assert_eq!((f.lower, f.upper), (-0.01, 0.01));
    model.check_configuration(&[0.09]).unwrap();
    let e = model.check_configuration(&[0.5]).unwrap_err();
    assert!(matches!(e, ModelError::OutsideLimits { .. }), "{e:?}");
    assert!(model.warnings().is_empty(), "{:?}", model.warnings());
}

/// A negative multiplier and an offset: `f = -0.02 q + 0.005` in [-0.01,
/// 0.01] is `q` in [-0.25, 0.75].
#[test]
fn a_negative_multiplier_and_offset_fold_with_the_ends_swapped() {
    let model = Model::from_urdf_str(&gripper(-0.02, 0.005, (-0.01, 0.01))).unwrap();
    let lead = joint(&model, "lead");
    assert!((lead.lower + 0.25).abs() < 1e-12, "{}", lead.lower);
    assert!((lead.upper - 0.75).abs() < 1e-12, "{}", lead.upper);
    assert!((lead.velocity.unwrap() - 1.0).abs() < 1e-15);
}

/// When no leader value keeps the follower in its limits, the leader keeps
/// its range, the follower's limits are dropped and a warning says so.
#[test]
fn a_fold_that_empties_the_leaders_range_is_a_warning() {
    // f = 0.1 q + 0.5 is in [0.35, 0.6] for q in [-1, 1]: never in +-0.01.
    let model = Model::from_urdf_str(&gripper(0.1, 0.5, (-0.01, 0.01))).unwrap();
    let lead = joint(&model, "lead");
    assert_eq!((lead.lower, lead.upper), (-1.0, 1.0));
    assert!(
        matches!(
            model.warnings(),
            [ModelWarning::MimicLimitsConflict { follower, leader, .. }] if follower == "f" && leader == "lead"
        ),
        "{:?}",
        model.warnings()
    );
    model.check_configuration(&[0.0]).unwrap();
}

/// Independent mimic joints keep their own limits and fold nothing.
#[test]
fn independent_mimic_joints_fold_nothing() {
    let model = Model::from_urdf_str_with_options(
        &gripper(0.1, 0.0, (-0.01, 0.01)),
        &UrdfOptions::new().with_mimic(MimicJoints::Independent),
    )
    .unwrap();
    assert_eq!(model.nq(), 2);
    let lead = joint(&model, "lead");
    assert_eq!(
        (lead.lower, lead.upper, lead.velocity),
        (-1.0, 1.0, Some(1.0))
    );
}

/// The issue's case in closed loop: a task pulls the finger 10 m away under
/// hard position and velocity limits built from the model. The follower
/// stays within its +-0.01 m and its 0.05 m/s (it used to reach 10 m at 10
/// times its velocity limit while every level said `Optimal`).
#[test]
fn a_follower_pulled_10_m_away_stays_within_its_limits() {
    use hqp::constraints::{JointPositionLimit, JointVelocityLimit};
    use hqp::model::KinematicState;
    use hqp::solver::{Hqp, HqpSettings};
    use hqp::tasks::FramePositionTask;
    use std::sync::Arc;

    const DT: f64 = 0.01;
    // A finger whose own limits are tight: f = 1.0 * lead, lead +-1 rad
    // and 1 rad/s, f +-0.01 m and 0.05 m/s.
    let model = Arc::new(Model::from_urdf_str(&gripper(1.0, 0.0, (-0.01, 0.01))).unwrap());
    let tip = model.frame_id("b").unwrap();
    let mut state = KinematicState::new(model.clone());
    let target = state.frame_pose(tip).unwrap().translation.vector
        + hqp::nalgebra::Vector3::new(10.0, 0.0, 0.0);
    let mut b = Hqp::builder(&model);
    b.task(
        0,
        FramePositionTask::new(tip, target)
            .unwrap()
            .with_gain(5.0)
            .unwrap(),
    );
    b.constraint(0, JointVelocityLimit::from_model(&model).unwrap());
    b.constraint(0, JointPositionLimit::from_model(&model));
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    let f = joint(&model, "f").clone();
    let m = f.mimic.unwrap();
    let (mut q, mut next, mut v) = (vec![0.0], vec![0.0], vec![0.0]);
    for tick in 0..300 {
        state.update(&q).unwrap();
        hqp.solve(&state, DT, &mut v).unwrap();
        model.integrate(&q, &v, DT, &mut next).unwrap();
        let value = m.multiplier * next[0] + m.offset;
        let speed = (m.multiplier * v[0]).abs();
        assert!(
            value >= f.lower - 1e-9 && value <= f.upper + 1e-9,
            "tick {tick}: finger at {value} m, limits [{}, {}]",
            f.lower,
            f.upper
        );
        assert!(
            speed <= 0.05 * (1.0 + 1e-9),
            "tick {tick}: finger at {speed} m/s"
        );
        std::mem::swap(&mut q, &mut next);
    }
    // It got there: pinned at its limit, not stuck at the start.
    assert!(
        (m.multiplier * q[0] + m.offset - 0.01).abs() < 1e-6
            || (m.multiplier * q[0] + m.offset + 0.01).abs() < 1e-6,
        "q = {q:?}"
    );
}

// ------------------------------------------------------------ bad inertials

/// A two-link robot whose `child` link has the given `<inertial>` body; the
/// base has 2 kg at (0, 0, 0.1).
fn with_inertial(inertial: &str) -> String {
    format!(
        r#"<robot name="masses">
  <link name="base"><inertial><origin xyz="0 0 0.1"/><mass value="2"/></inertial></link>
  <link name="child">{inertial}</link>
  <joint name="j" type="revolute">
    <parent link="base"/><child link="child"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
</robot>"#
    )
}

/// Each bad `<inertial>` is skipped with a warning naming the link and the
/// line (4), the link counts as massless, and the rest of the model loads.
#[test]
fn bad_inertials_are_skipped_with_a_warning() {
    for (inertial, reason) in [
        (
            r#"<inertial><mass value="-1"/></inertial>"#,
            "negative mass",
        ),
        (r#"<inertial><mass value="nan"/></inertial>"#, "not finite"),
        (r#"<inertial><mass value="inf"/></inertial>"#, "not finite"),
        (r#"<inertial><mass value="-inf"/></inertial>"#, "not finite"),
        (
            r#"<inertial><mass value="1e400"/></inertial>"#,
            "not finite",
        ),
        (
            r#"<inertial><mass value="abc"/></inertial>"#,
            "not a number",
        ),
        (r#"<inertial><mass value="1 2"/></inertial>"#, "numbers"),
        (r#"<inertial><mass/></inertial>"#, "without a value"),
        (r#"<inertial><origin xyz="0 0 0"/></inertial>"#, "no <mass>"),
        (r#"<inertial/>"#, "no <mass>"),
        (
            r#"<inertial><origin xyz="nan 0 0"/><mass value="1"/></inertial>"#,
            "not finite",
        ),
        (
            r#"<inertial><origin xyz="0 0"/><mass value="1"/></inertial>"#,
            "numbers",
        ),
        (
            r#"<inertial><origin rpy="0 inf 0"/><mass value="1"/></inertial>"#,
            "not finite",
        ),
    ] {
        let model = Model::from_urdf_str(&with_inertial(inertial))
            .unwrap_or_else(|e| panic!("{inertial}: {e}"));
        match model.warnings() {
            [
                ModelWarning::InertialSkipped {
                    link,
                    line,
                    reason: r,
                },
            ] => {
                assert_eq!((link.as_str(), *line), ("child", Some(3)), "{inertial}");
                assert!(r.contains(reason), "{inertial}: `{r}`, expected `{reason}`");
            }
            other => panic!("{inertial}: {other:?}"),
        }
        let text = model.warnings()[0].to_string();
        assert!(
            text.contains("child") && text.contains("massless"),
            "{text}"
        );
        let child = model.frame_id("child").unwrap();
        assert_eq!(model.inertial(child).unwrap(), None, "{inertial}");
        assert_eq!(model.total_mass(), 2.0, "{inertial}");
    }
}

/// Zero mass is a valid mass; a missing `<origin>` puts the centre at the
/// link origin; `rpy` does not move it; a second `<inertial>` is ignored
/// with a warning (urdfdom reads the first).
#[test]
fn valid_inertials_load_as_written() {
    let model = Model::from_urdf_str(&with_inertial(
        r#"<inertial><origin xyz="0.5 0 0" rpy="0 1.5 0"/><mass value="3"/></inertial>
           <inertial><mass value="100"/></inertial>"#,
    ))
    .unwrap();
    assert!(
        matches!(model.warnings(), [ModelWarning::RepeatedElement { element, line: 4 }] if element.contains("child")),
        "{:?}",
        model.warnings()
    );
    assert_eq!(model.total_mass(), 5.0);
    let child = model.frame_id("child").unwrap();
    let inertial = model.inertial(child).unwrap().unwrap();
    assert_eq!(
        (inertial.mass, inertial.center_of_mass),
        (3.0, hqp::nalgebra::Vector3::new(0.5, 0.0, 0.0))
    );
    for inertial in [
        r#"<inertial><mass value="0"/></inertial>"#,
        r#"<inertial><mass value="0"/><inertia ixx="nan"/></inertial>"#,
    ] {
        let model = Model::from_urdf_str(&with_inertial(inertial)).unwrap();
        assert!(model.warnings().is_empty(), "{inertial}");
        let child = model.frame_id("child").unwrap();
        assert_eq!(model.inertial(child).unwrap().unwrap().mass, 0.0);
        assert_eq!(model.total_mass(), 2.0);
    }
    // The inertia tensor is not read, so a bad one costs nothing.
}

/// Masses that overflow when summed are refused at load.
#[test]
fn masses_that_overflow_are_a_typed_error() {
    let xml = with_inertial(r#"<inertial><mass value="1e308"/></inertial>"#)
        .replace(r#"value="2""#, r#"value="1.7e308""#);
    match Model::from_urdf_str(&xml) {
        Err(ModelError::NonFinite { context }) => assert!(context.contains("mass"), "{context}"),
        other => panic!("{other:?}"),
    }
}

/// A model without mass has no centre of mass: typed errors from the state,
/// the task and the hierarchy's build, never NaN.
#[test]
fn a_massless_model_has_no_center_of_mass() {
    use hqp::model::{KinematicState, ModelErrorKind};
    use hqp::tasks::{CenterOfMassTask, Task, TaskError};
    for xml in [
        with_inertial("").replace(r#"value="2""#, r#"value="0""#),
        with_inertial(r#"<inertial><mass value="-3"/></inertial>"#)
            .replace(r#"value="2""#, r#"value="nan""#),
    ] {
        let model = std::sync::Arc::new(Model::from_urdf_str(&xml).unwrap());
        assert_eq!(model.total_mass(), 0.0);
        let state = KinematicState::new(model.clone());
        assert!(matches!(state.center_of_mass(), Err(ModelError::Massless)));
        let mut jac = faer::Mat::zeros(3, model.nv());
        assert!(matches!(
            state.center_of_mass_jacobian_into(jac.as_mut()),
            Err(ModelError::Massless)
        ));
        let massless = TaskError::Model(ModelErrorKind::Massless);
        assert_eq!(CenterOfMassTask::from_state(&state).unwrap_err(), massless);
        let mut task = CenterOfMassTask::new(hqp::nalgebra::Vector3::zeros()).unwrap();
        assert_eq!(task.prepare(&model).unwrap_err(), massless);
        let (mut e, mut jac) = ([0.0; 3], faer::Mat::zeros(3, model.nv()));
        assert_eq!(
            task.evaluate(&state, &mut e, jac.as_mut()).unwrap_err(),
            massless
        );
        let mut builder = hqp::solver::Hqp::builder(&model);
        builder.task(0, task);
        assert!(builder.build(hqp::solver::HqpSettings::default()).is_err());
    }
}

/// A centre of mass whose weighted sum overflows is a typed error, and the
/// task refuses non-finite targets and an empty axis set.
#[test]
fn overflowing_center_of_mass_and_bad_task_input_are_typed_errors() {
    use hqp::model::KinematicState;
    use hqp::nalgebra::Vector3;
    use hqp::tasks::{CenterOfMassTask, TaskError};
    let xml =
        with_inertial(r#"<inertial><origin xyz="1e300 0 0"/><mass value="1e300"/></inertial>"#);
    let model = std::sync::Arc::new(Model::from_urdf_str(&xml).unwrap());
    let state = KinematicState::new(model);
    assert!(matches!(
        state.center_of_mass(),
        Err(ModelError::NonFiniteResult {
            operation: "center of mass",
            index: 0
        })
    ));
    for target in [f64::NAN, f64::INFINITY] {
        assert!(matches!(
            CenterOfMassTask::new(Vector3::new(0.0, target, 0.0)),
            Err(TaskError::InvalidParameter { .. })
        ));
        let mut task = CenterOfMassTask::new(Vector3::zeros()).unwrap();
        assert!(task.set_target(Vector3::new(target, 0.0, 0.0)).is_err());
        assert_eq!(task.target(), &Vector3::zeros());
    }
    assert!(matches!(
        CenterOfMassTask::new(Vector3::zeros())
            .unwrap()
            .with_axes([false; 3]),
        Err(TaskError::InvalidParameter { .. })
    ));
    assert!(
        CenterOfMassTask::new(Vector3::zeros())
            .unwrap()
            .with_gain(-1.0)
            .is_err()
    );
}

/// urdf-rs accepts negative and non-finite masses; the conversion skips them
/// with the same warning (no line), and reads a missing `<inertial>` as
/// massless.
#[cfg(feature = "urdf-rs")]
#[test]
fn urdf_rs_inertials_are_checked_too() {
    for (inertial, reason) in [
        (
            r#"<inertial><mass value="-1"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>"#,
            "negative",
        ),
        (
            r#"<inertial><mass value="NaN"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>"#,
            "non-finite",
        ),
        (
            r#"<inertial><origin xyz="inf 0 0"/><mass value="1"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>"#,
            "origin",
        ),
    ] {
        let xml = with_inertial(inertial).replace(
            r#"<mass value="2"/>"#,
            r#"<mass value="2"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>"#,
        );
        let robot = urdf_rs::read_from_string(&xml).unwrap_or_else(|e| panic!("{inertial}: {e}"));
        let model = Model::from_urdf_robot(&robot, &UrdfOptions::new()).unwrap();
        assert!(
            matches!(model.warnings(), [ModelWarning::InertialSkipped { link, line: None, reason: r }] if link == "child" && r.contains(reason)),
            "{inertial}: {:?}",
            model.warnings()
        );
        assert_eq!(model.total_mass(), 2.0);
    }
    let robot = urdf_rs::read_from_string(&with_inertial("").replace(
        r#"<mass value="2"/>"#,
        r#"<mass value="2"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>"#,
    ))
    .unwrap();
    let model = Model::from_urdf_robot(&robot, &UrdfOptions::new()).unwrap();
    assert!(model.warnings().is_empty());
    assert_eq!(model.total_mass(), 2.0);
}

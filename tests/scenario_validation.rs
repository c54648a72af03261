//! A bad scenario or run length is refused when it is read, with an error
//! naming the JSON field, within a second, with no panic, no abort and no
//! hang. Each case loads the committed scenario (`data/paper_trial.json`),
//! changes one field and reads it back; the committed bad files of
//! `tests/fixtures/bad_scenarios/` (which `.ci/run` feeds to the example)
//! are checked here too.
//!
//! Before, a rotation of `-I` hung in `Rotation3::from_matrix`, a zero,
//! scaled or mirrored rotation was silently replaced by some rotation,
//! `dt = 1e-12` or `t_max = 1e9` aborted reserving the trace, and a negative
//! `dt` or `t_max` ran no tick and succeeded.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use hqp::trial::{
    self, ArgError, Formulation, MAX_TICKS, SCENARIO, Scenario, ScenarioError, Trial, TrialError,
};
use serde_json::{Value, json};

/// Runs `f` on a thread and returns its result, failing the test if it
/// panics or takes more than a second (a hang).
fn within_a_second<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(Duration::from_secs(1)) {
        Ok(v) => v,
        Err(mpsc::RecvTimeoutError::Timeout) => panic!("took more than a second (hang?)"),
        Err(mpsc::RecvTimeoutError::Disconnected) => panic!("panicked"),
    }
}

fn data_dir() -> PathBuf {
    Path::new(SCENARIO).parent().unwrap().to_owned()
}

/// The committed scenario as JSON.
fn committed() -> Value {
    serde_json::from_str(&std::fs::read_to_string(SCENARIO).unwrap()).unwrap()
}

/// The committed scenario with the value at JSON `pointer` replaced, set up
/// as a robust trial (load + rig + hierarchy), within a second.
fn set_up_with(pointer: &str, value: Value) -> Result<Trial, TrialError> {
    let mut v = committed();
    *v.pointer_mut(pointer)
        .unwrap_or_else(|| panic!("no {pointer}")) = value;
    let text = v.to_string();
    within_a_second(move || {
        let scenario = Scenario::from_json(&text, data_dir())?;
        Trial::new(scenario, Formulation::Robust, Default::default())
    })
}

/// The scenario error of a set-up that must fail.
fn refused(pointer: &str, value: Value) -> ScenarioError {
    match set_up_with(pointer, value.clone()) {
        Err(TrialError::Scenario(e)) => {
            // The message names the field too.
            let field = e.field().expect("a field");
            assert!(e.to_string().contains(field), "{e}");
            e
        }
        Err(e) => panic!("{pointer} = {value}: not a scenario error: {e:?}"),
        Ok(_) => panic!("{pointer} = {value} was accepted"),
    }
}

/// A rotation block in a 4x4 transform with the committed translation.
fn transform(r: [[f64; 3]; 3], z: f64) -> Value {
    json!([
        [r[0][0], r[0][1], r[0][2], 0.0],
        [r[1][0], r[1][1], r[1][2], 0.0],
        [r[2][0], r[2][1], r[2][2], z],
        [0.0, 0.0, 0.0, 1.0]
    ])
}

fn assert_not_a_rotation(e: ScenarioError, field: &str) {
    assert!(
        matches!(e, ScenarioError::NotARotation { .. }),
        "{e:?} should be NotARotation"
    );
    assert_eq!(e.field(), Some(field));
}

#[test]
fn the_committed_scenario_is_valid_and_its_urdf_is_next_to_it() {
    let s = within_a_second(|| Scenario::load(SCENARIO)).unwrap();
    assert_eq!(s.urdf_path(), data_dir().join("vs050.urdf"));
    Trial::new(s, Formulation::Paper, Default::default()).unwrap();
}

#[test]
fn a_minus_identity_rotation_is_refused_not_a_hang() {
    let minus_i = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
    let e = refused("/endoscope/T_flange_tip", transform(minus_i, 0.3));
    assert_not_a_rotation(e, "endoscope.T_flange_tip");
    let e = refused("/camera/T_flange_camera", transform(minus_i, 0.3));
    assert_not_a_rotation(e, "camera.T_flange_camera");
}

#[test]
fn a_mirrored_rotation_is_refused() {
    let mirror = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
    let e = refused("/endoscope/T_flange_tip", transform(mirror, 0.3));
    match e {
        ScenarioError::NotARotation {
            orthonormality_error,
            det,
            ..
        } => {
            assert_eq!(orthonormality_error, 0.0);
            assert_eq!(det, -1.0);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_zero_rotation_is_refused() {
    let e = refused("/camera/T_flange_camera", transform([[0.0; 3]; 3], 0.3));
    assert_not_a_rotation(e, "camera.T_flange_camera");
}

#[test]
fn a_scaled_rotation_is_refused() {
    let twice = [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]];
    let e = refused("/endoscope/T_flange_tip", transform(twice, 0.3));
    assert_not_a_rotation(e, "endoscope.T_flange_tip");
    // Off by more than the tolerance (1e-6), in one entry.
    let nearly = [[1.0 + 1e-5, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let e = refused("/endoscope/T_flange_tip", transform(nearly, 0.3));
    assert_not_a_rotation(e, "endoscope.T_flange_tip");
}

#[test]
fn a_proper_rotation_within_the_tolerance_is_accepted() {
    // A half turn about z (the trace is -1: the case from_matrix is worst
    // at; about z, so the camera still looks at the targets, which the rig
    // checks) and the identity off by 1e-7.
    let half_turn = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
    let t = set_up_with("/camera/T_flange_camera", transform(half_turn, 0.3)).unwrap();
    let pose = t.scenario.flange_from_camera().unwrap();
    assert!((pose.rotation.angle() - std::f64::consts::PI).abs() < 1e-12);
    let nearly = [[1.0 + 1e-7, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let t = set_up_with("/endoscope/T_flange_tip", transform(nearly, 0.3)).unwrap();
    let q = t.scenario.flange_from_tip().unwrap().rotation;
    assert!((q.into_inner().norm() - 1.0).abs() < 1e-15);
}

#[test]
fn a_transform_whose_last_row_is_not_0001_is_refused() {
    let mut v = transform([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], 0.3);
    v[3] = json!([0.0, 0.0, 0.3, 1.0]);
    let e = refused("/endoscope/T_flange_tip", v);
    assert!(matches!(e, ScenarioError::LastRow { .. }), "{e:?}");
    assert_eq!(e.field(), Some("endoscope.T_flange_tip"));
}

fn assert_out_of_range(e: ScenarioError, field: &str) {
    assert!(matches!(e, ScenarioError::OutOfRange { .. }), "{e:?}");
    assert_eq!(e.field(), Some(field));
}

#[test]
fn a_tiny_dt_is_refused() {
    assert_out_of_range(refused("/control/dt", json!(1e-12)), "control.dt");
}

#[test]
fn a_huge_t_max_is_refused() {
    assert_out_of_range(refused("/control/t_max", json!(1e9)), "control.t_max");
}

#[test]
fn a_negative_dt_is_refused() {
    assert_out_of_range(refused("/control/dt", json!(-0.002)), "control.dt");
}

#[test]
fn a_negative_or_zero_t_max_is_refused() {
    assert_out_of_range(refused("/control/t_max", json!(-20.0)), "control.t_max");
    assert_out_of_range(refused("/control/t_max", json!(0.0)), "control.t_max");
    // Shorter than one tick.
    assert_out_of_range(refused("/control/t_max", json!(0.001)), "control.t_max");
}

#[test]
fn a_q0_outside_the_joint_limits_is_refused() {
    let mut q0 = committed()["q0"].clone();
    q0[2] = json!(3.0); // joint_3: [-2.094, 2.635] rad
    match refused("/q0", q0) {
        ScenarioError::OutsideJointLimits {
            index,
            joint,
            value,
            upper,
            ..
        } => {
            assert_eq!((index, joint.as_str(), value), (2, "joint_3", 3.0));
            assert_eq!(upper, 2.635447171);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_q0_of_the_wrong_length_is_refused() {
    let e = refused("/q0", json!([0.0, 0.5, 1.4, 0.0, 0.6]));
    assert!(
        matches!(
            e,
            ScenarioError::WrongLength {
                field: "q0",
                expected: 6,
                actual: 5
            }
        ),
        "{e:?}"
    );
}

#[test]
fn an_unknown_target_marker_is_refused() {
    match refused("/targets", json!(["M1", "M9", "M3"])) {
        ScenarioError::UnknownMarker {
            field: "targets",
            index: Some(1),
            name,
            available,
        } => {
            assert_eq!(name, "M9");
            assert_eq!(available, "M0, M1, M2, M3");
        }
        other => panic!("{other:?}"),
    }
    let e = refused("/targets", json!([]));
    assert!(
        matches!(e, ScenarioError::Empty { field: "targets" }),
        "{e:?}"
    );
}

/// JSON has no NaN or infinity: such text is refused by the reader (with
/// its position), and a NaN put into a `Scenario` in code is refused by
/// `validate` with its field.
#[test]
fn non_finite_numbers_are_refused() {
    let text = std::fs::read_to_string(SCENARIO).unwrap();
    let dt_line = 1 + text.lines().position(|l| l.contains("\"dt\"")).unwrap();
    for bad in ["NaN", "1e999", "-1e999", "Infinity"] {
        let t = text.replacen("\"dt\": 0.002", &format!("\"dt\": {bad}"), 1);
        assert_ne!(t, text);
        let e = within_a_second(move || Scenario::from_json(&t, data_dir())).unwrap_err();
        assert!(
            matches!(e, ScenarioError::Json { line, .. } if line == dt_line),
            "{bad}: {e:?}"
        );
    }
    let good = Scenario::load(SCENARIO).unwrap();
    let mut s = good.clone();
    s.control.dt = f64::NAN;
    assert_eq!(s.validate().unwrap_err().field(), Some("control.dt"));
    let mut s = good.clone();
    s.gains.visual = f64::INFINITY;
    assert_eq!(s.validate().unwrap_err().field(), Some("gains.visual"));
    let mut s = good.clone();
    s.endoscope.flange_from_tip[1][1] = f64::NAN;
    assert!(matches!(
        s.validate().unwrap_err(),
        ScenarioError::NotFinite {
            field: "endoscope.T_flange_tip",
            index: 5
        }
    ));
    let mut s = good.clone();
    s.markers.get_mut("M2").unwrap()[0] = f64::NAN;
    assert_eq!(s.validate().unwrap_err().field(), Some("markers"));
    let mut s = good;
    s.q0[4] = f64::NAN;
    assert!(matches!(
        s.validate().unwrap_err(),
        ScenarioError::NotFinite {
            field: "q0",
            index: 4
        }
    ));
}

/// The other values the trial uses, one bad value each.
#[test]
fn every_other_value_is_checked() {
    for (pointer, value, field) in [
        ("/control/dt", json!(2.0), "control.dt"),
        ("/control/t_max", json!(3601.0), "control.t_max"),
        ("/camera/width", json!(0.0), "camera.width"),
        ("/camera/height", json!(1e6), "camera.height"),
        ("/camera/fx", json!(-1100.0), "camera.fx"),
        ("/camera/fy", json!(0.0), "camera.fy"),
        ("/camera/cx", json!(3000.0), "camera.cx"),
        ("/camera/cy", json!(-1.0), "camera.cy"),
        ("/reach_threshold_px", json!(0.0), "reach_threshold_px"),
        ("/reach_threshold_px", json!(1e5), "reach_threshold_px"),
        ("/gains/rcm", json!(-1.0), "gains.rcm"),
        ("/gains/visual", json!(1e4), "gains.visual"),
        (
            "/formulations/paper/reg",
            json!(-1e-6),
            "formulations.paper.reg",
        ),
        (
            "/formulations/robust/level1/constraints/0/max_m",
            json!(0.04),
            "formulations.robust.level1.constraints[0].max_m",
        ),
        (
            "/formulations/robust/level1/constraints/0/min_m",
            json!(-20.0),
            "formulations.robust.level1.constraints[0].min_m",
        ),
        (
            "/formulations/robust/level3/tasks/0/gain",
            json!(-1.0),
            "formulations.robust.level3.tasks[0].gain",
        ),
    ] {
        let e = refused(pointer, value.clone());
        assert_eq!(e.field(), Some(field), "{pointer} = {value}: {e}");
    }
    let e = refused("/formulations/robust/level1/constraints", json!([]));
    assert_eq!(e.field(), Some("formulations.robust.level1.constraints"));
    let e = refused("/flange_frame", json!("flang"));
    assert!(
        matches!(
            e,
            ScenarioError::Model {
                field: "flange_frame",
                ..
            }
        ),
        "{e:?}"
    );
    let e = refused("/urdf", json!("no_such.urdf"));
    assert!(
        matches!(e, ScenarioError::Model { field: "urdf", .. }),
        "{e:?}"
    );
}

/// A relative `urdf` is relative to the scenario file's folder; an absolute
/// one is used as is.
#[test]
fn a_relative_urdf_is_relative_to_the_scenario_file() {
    let dir = std::env::temp_dir().join(format!("hqp_scenario_validation_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("copy.json");
    std::fs::write(&file, committed().to_string()).unwrap();
    // `vs050.urdf` is not next to the copy.
    let s = Scenario::load(&file).unwrap();
    assert_eq!(s.urdf_path(), dir.join("vs050.urdf"));
    assert!(matches!(
        Trial::new(s, Formulation::Robust, Default::default()),
        Err(TrialError::Scenario(ScenarioError::Model {
            field: "urdf",
            ..
        }))
    ));
    let mut v = committed();
    v["urdf"] = json!(data_dir().join("vs050.urdf"));
    std::fs::write(&file, v.to_string()).unwrap();
    let s = Scenario::load(&file).unwrap();
    Trial::new(s, Formulation::Robust, Default::default()).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_missing_or_broken_file_is_refused() {
    let e = Scenario::load("no/such/scenario.json").unwrap_err();
    assert!(matches!(e, ScenarioError::Read { .. }), "{e:?}");
    let e = Scenario::from_json("{\"urdf\": 1}", data_dir()).unwrap_err();
    assert!(matches!(e, ScenarioError::Json { .. }), "{e:?}");
    let e = Scenario::from_json("{\"urdf\": \"vs050.urdf\"}", data_dir()).unwrap_err();
    assert!(e.to_string().contains("missing field"), "{e}");
}

/// A huge or bad `--duration` is refused by the shared parser (the
/// examples' `--duration`), and a run too long or shorter than a tick is
/// refused before its first tick.
#[test]
fn a_huge_duration_is_refused() {
    for text in ["1e6", "1e20", "3600.5", "inf", "NaN", "-1", "0"] {
        assert!(
            matches!(
                trial::parse_duration(text),
                Err(ArgError::OutOfRange {
                    flag: "--duration",
                    ..
                })
            ),
            "{text}: {:?}",
            trial::parse_duration(text)
        );
    }
    assert!(matches!(
        trial::parse_duration("20s"),
        Err(ArgError::NotANumber { .. })
    ));
    assert_eq!(trial::parse_duration("3600"), Ok(3600.0));
    assert_eq!(trial::parse_duration("0.5"), Ok(0.5));
    // bcap_sim's --duration: zero allowed, as a Duration.
    assert!(matches!(
        trial::parse_wall_duration("1e20"),
        Err(ArgError::OutOfRange { .. })
    ));
    assert_eq!(trial::parse_wall_duration("0"), Ok(Duration::ZERO));
    assert_eq!(
        trial::parse_wall_duration("0.5"),
        Ok(Duration::from_millis(500))
    );

    let mut t = set_up_with("/control/dt", json!(0.002)).unwrap();
    for d in [1e6, 0.001, -1.0, f64::NAN] {
        assert!(
            matches!(
                t.run(Some(d), &mut trial::euler),
                Err(TrialError::InvalidDuration { .. })
            ),
            "{d}"
        );
    }
    assert_eq!(t.ticks(Some(0.5)).unwrap(), 250);
}

#[test]
fn more_ticks_than_the_cap_are_refused_before_the_first() {
    // Each value in range, together 3.6e8 ticks.
    let mut v = committed();
    v["control"]["dt"] = json!(1e-5);
    v["control"]["t_max"] = json!(3600.0);
    let text = v.to_string();
    let e = within_a_second(move || {
        let scenario = Scenario::from_json(&text, data_dir()).unwrap();
        let mut t = Trial::new(scenario, Formulation::Robust, Default::default()).unwrap();
        t.run(None, &mut trial::euler).unwrap_err()
    });
    assert!(
        matches!(e, TrialError::TooManyTicks { max: MAX_TICKS, .. }),
        "{e:?}"
    );
    assert!(e.is_bad_input());
}

/// The committed bad files `.ci/run` gives `endoscope_tracking`: each is
/// refused with its field (and every file there is listed here).
#[test]
fn the_committed_bad_scenarios_are_refused() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/bad_scenarios");
    let expected = [
        ("huge_t_max.json", Some("control.t_max")),
        (
            "minus_identity_rotation.json",
            Some("endoscope.T_flange_tip"),
        ),
        ("mirrored_rotation.json", Some("camera.T_flange_camera")),
        ("negative_dt.json", Some("control.dt")),
        ("negative_t_max.json", Some("control.t_max")),
        ("q0_outside_limits.json", Some("q0")),
        ("q0_wrong_length.json", Some("q0")),
        ("tiny_dt.json", Some("control.dt")),
        // Not a field: the run is refused before its first tick.
        ("too_many_ticks.json", None),
        ("unknown_target.json", Some("targets")),
        // Issue 25 (tests/bad_trial_scenarios.rs has their errors).
        (
            "camera_far_behind_flange.json",
            Some("camera.T_flange_camera"),
        ),
        ("flange_is_base.json", Some("flange_frame")),
        ("huge_endoscope.json", Some("endoscope.T_flange_tip")),
        ("marker_behind_camera.json", Some("targets")),
        ("marker_far_away.json", Some("markers")),
        ("tiny_focal_length.json", Some("camera.fx")),
        ("trocar_far_away.json", Some("trocar.p")),
        ("zero_length_shaft.json", Some("endoscope.T_flange_tip")),
    ];
    let mut expected_files: Vec<String> = expected.iter().map(|(f, _)| f.to_string()).collect();
    expected_files.sort();
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".json"))
        .collect();
    files.sort();
    assert_eq!(files, expected_files);
    for (file, field) in expected {
        let path = dir.join(file);
        let e = within_a_second(move || {
            let scenario = Scenario::load(&path)?;
            let t = Trial::new(scenario, Formulation::Robust, Default::default())?;
            t.ticks(None)
        })
        .unwrap_err();
        assert!(e.is_bad_input(), "{file}: {e:?}");
        match (&e, field) {
            (TrialError::Scenario(s), Some(field)) => assert_eq!(s.field(), Some(field), "{file}"),
            (TrialError::TooManyTicks { .. }, None) => {}
            _ => panic!("{file}: {e:?}"),
        }
    }
}

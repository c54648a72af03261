//! Bad trial scenarios, third round (issue 25): every value the trial reads
//! has a range that means something physically, and a value outside it is
//! refused at validation with its field named (exit 2 of the examples),
//! within a second; the scenario file is read bounded (a FIFO, `/dev/zero`,
//! a file past the cap); the trace is bounded whatever the marker count.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use hqp::trial::{
    self, Formulation, MAX_SCENARIO_BYTES, MAX_TRACED_MARKERS, SCENARIO, Scenario, ScenarioError,
    Trial, TrialError,
};
use serde_json::{Value, json};

fn within<T: Send + 'static>(limit: Duration, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(limit) {
        Ok(v) => v,
        Err(mpsc::RecvTimeoutError::Timeout) => panic!("took more than {limit:?} (hang?)"),
        Err(mpsc::RecvTimeoutError::Disconnected) => panic!("panicked"),
    }
}

fn data_dir() -> PathBuf {
    Path::new(SCENARIO).parent().unwrap().to_owned()
}

fn committed() -> Value {
    serde_json::from_str(&std::fs::read_to_string(SCENARIO).unwrap()).unwrap()
}

/// The committed scenario with `pointer` set to `value`, set up as a robust
/// trial (load, rig, hierarchy), within a second.
fn set_up_with(pointer: &str, value: Value) -> Result<Trial, TrialError> {
    let mut v = committed();
    *v.pointer_mut(pointer)
        .unwrap_or_else(|| panic!("no {pointer}")) = value;
    set_up(v)
}

fn set_up(v: Value) -> Result<Trial, TrialError> {
    let text = v.to_string();
    within(Duration::from_secs(1), move || {
        let scenario = Scenario::from_json(&text, data_dir())?;
        Trial::new(scenario, Formulation::Robust, Default::default())
    })
}

/// The error, which must be bad input naming `field`.
fn refused(result: Result<Trial, TrialError>, field: &str) -> ScenarioError {
    let e = result.expect_err("must be refused");
    assert!(e.is_bad_input(), "{e:?}");
    match e {
        TrialError::Scenario(s) => {
            assert_eq!(s.field(), Some(field), "{s:?}");
            assert!(s.to_string().contains(field), "{s}");
            s
        }
        other => panic!("expected a scenario error naming {field}, got {other:?}"),
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hqp-bad-trial-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

// ------------------------------------------------------------ reads

#[test]
fn dev_zero_as_scenario_is_refused_as_not_a_file() {
    let e = within(Duration::from_secs(30), || {
        Scenario::load("/dev/zero").unwrap_err()
    });
    assert!(
        matches!(
            e,
            ScenarioError::NotAFile {
                kind: "character device",
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn a_fifo_as_scenario_is_refused_without_blocking() {
    let dir = temp_dir("fifo");
    let path = dir.join("scenario.json");
    let status = std::process::Command::new("mkfifo")
        .arg(&path)
        .status()
        .expect("mkfifo(1) is needed for this test");
    assert!(status.success());
    let e = within(Duration::from_secs(30), move || {
        Scenario::load(&path).unwrap_err()
    });
    assert!(
        matches!(e, ScenarioError::NotAFile { kind: "FIFO", .. }),
        "{e:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A sparse file one byte past the cap: refused, after reading at most the
/// cap (16 MiB), whatever the file's size.
#[test]
fn a_scenario_past_the_cap_is_refused() {
    let dir = temp_dir("large");
    let path = dir.join("scenario.json");
    let file = std::fs::File::create(&path).unwrap();
    file.set_len(MAX_SCENARIO_BYTES as u64 + 1).unwrap();
    drop(file);
    let e = Scenario::load(&path).unwrap_err();
    assert!(
        matches!(e, ScenarioError::TooLarge { max, .. } if max == MAX_SCENARIO_BYTES),
        "{e:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

// ------------------------------------------------------------ ranges

/// A trocar 1e300 m away used to pass validation and then spin forever in
/// the plots (with `--no-plots`: "RCM error: max inf mm", exit 0).
#[test]
fn a_trocar_1e300_m_away_is_refused() {
    let e = refused(
        set_up_with("/trocar/p", json!([1e300, 0.0, 0.268])),
        "trocar.p",
    );
    assert!(matches!(e, ScenarioError::Length { .. }), "{e:?}");
}

#[test]
fn a_trocar_beyond_the_workspace_is_refused_and_one_inside_is_not() {
    refused(
        set_up_with("/trocar/p", json!([10.5, 0.0, 0.0])),
        "trocar.p",
    );
    set_up_with("/trocar/p", json!([0.565, 0.0, 0.268])).unwrap();
}

#[test]
fn a_marker_1e300_m_away_is_refused() {
    let e = refused(
        set_up_with("/markers/M0", json!([0.6, 1e300, 0.176])),
        "markers",
    );
    assert!(
        matches!(&e, ScenarioError::MarkerOutOfRange { name, .. } if name == "M0"),
        "{e:?}"
    );
}

#[test]
fn a_subnormal_focal_length_is_refused() {
    for (pointer, field) in [("/camera/fx", "camera.fx"), ("/camera/fy", "camera.fy")] {
        let e = refused(set_up_with(pointer, json!(5e-324)), field);
        assert!(matches!(e, ScenarioError::OutOfRange { .. }), "{e:?}");
        refused(set_up_with(pointer, json!(0.5)), field);
    }
}

#[test]
fn an_image_below_one_pixel_is_refused() {
    refused(set_up_with("/camera/width", json!(0.5)), "camera.width");
    refused(
        set_up_with("/camera/height", json!(1e-300)),
        "camera.height",
    );
}

#[test]
fn a_camera_1e6_m_behind_the_flange_is_refused() {
    let e = refused(
        set_up_with("/camera/T_flange_camera/2/3", json!(-1e6)),
        "camera.T_flange_camera",
    );
    assert!(matches!(e, ScenarioError::Length { .. }), "{e:?}");
}

#[test]
fn a_1e20_m_endoscope_is_refused() {
    refused(
        set_up_with("/endoscope/T_flange_tip/2/3", json!(1e20)),
        "endoscope.T_flange_tip",
    );
    refused(
        set_up_with("/endoscope/T_flange_tip/2/3", json!(2.5)),
        "endoscope.T_flange_tip",
    );
}

/// A zero-length shaft has no line for the RCM task: it used to exit 1 at
/// run time; now it is refused at validation.
#[test]
fn a_zero_length_shaft_is_refused() {
    for length in [0.0, 1e-3] {
        let e = refused(
            set_up_with("/endoscope/T_flange_tip/2/3", json!(length)),
            "endoscope.T_flange_tip",
        );
        assert!(
            matches!(e, ScenarioError::Length { value_m, .. } if value_m == length),
            "{e:?}"
        );
    }
}

/// A target behind the camera at q0 used to exit 1 at run time; now the
/// rig refuses it naming `targets` and the marker.
#[test]
fn a_target_behind_the_camera_is_refused_at_set_up() {
    let e = refused(set_up_with("/markers/M2/2", json!(1.0)), "targets");
    assert!(
        matches!(&e, ScenarioError::TargetBehindCamera { index: 1, name, depth_m } if name == "M2" && *depth_m < 0.0),
        "{e:?}"
    );
}

/// A marker that is not a target may be anywhere in the workspace, even
/// behind the camera: only targets must be in view.
#[test]
fn a_marker_that_is_no_target_may_be_behind_the_camera() {
    set_up_with("/markers/M0/2", json!(1.0)).unwrap();
}

/// The flange named as the base (or a frame fixed to it) cannot move the
/// endoscope: refused naming `flange_frame`.
#[test]
fn a_flange_fixed_to_the_base_is_refused() {
    for frame in ["world", "base_link"] {
        let e = refused(set_up_with("/flange_frame", json!(frame)), "flange_frame");
        assert!(matches!(e, ScenarioError::FlangeNotMoved { .. }), "{e:?}");
    }
}

/// The tighter ranges still accept the paper's scenario.
#[test]
fn the_committed_scenario_still_validates() {
    set_up(committed()).unwrap();
}

// ------------------------------------------------------------ the trace

/// 100 000 markers (about 3 MB of JSON) used to abort: the trace kept
/// every marker's pixel every tick. It now keeps the first
/// MAX_TRACED_MARKERS, so the run's memory does not grow with the markers.
#[test]
fn a_scenario_with_100k_markers_runs_with_a_bounded_trace() {
    let mut v = committed();
    let markers = v["markers"].as_object_mut().unwrap();
    for i in 0..100_000 {
        let x = 0.55 + 1e-7 * i as f64;
        markers.insert(format!("X{i:06}"), json!([x, 0.0, 0.176]));
    }
    let text = v.to_string();
    assert!(
        text.len() > 2_500_000 && text.len() < MAX_SCENARIO_BYTES,
        "{}",
        text.len()
    );
    let outcome = within(Duration::from_secs(120), move || {
        let scenario = Scenario::from_json(&text, data_dir()).unwrap();
        assert_eq!(scenario.markers.len(), 100_004);
        let mut trial = Trial::new(scenario, Formulation::Robust, Default::default()).unwrap();
        assert_eq!(trial.marker_names().len(), MAX_TRACED_MARKERS);
        trial.run(Some(0.1), &mut trial::euler).unwrap()
    });
    assert_eq!(outcome.ticks(), 50);
    assert!(
        outcome
            .trace
            .iter()
            .all(|t| t.marker_pixels.len() == MAX_TRACED_MARKERS)
    );
}

/// The paper's four markers are all traced, as before.
#[test]
fn the_papers_markers_are_all_traced() {
    let trial = set_up(committed()).unwrap();
    assert_eq!(trial.marker_names(), ["M0", "M1", "M2", "M3"]);
}

//! The robot with its endoscope and camera, and the scenario checks that
//! need the model.

use std::sync::Arc;

use nalgebra::{Point3, Vector3};

use super::{Scenario, ScenarioError, TrialError};
use crate::model::{FrameId, KinematicState, Model};
use crate::tasks::{FramePoint, PinholeCamera, Shaft};

/// Joints of the trial's arm: the trace records `q` and `qdot` as
/// `[f64; 6]`.
const JOINTS: usize = 6;

/// The robot with its endoscope and camera.
#[derive(Debug, Clone)]
pub struct Rig {
    /// The robot model, with the frames `endoscope_tip` and `camera`
    /// attached to the flange.
    pub model: Arc<Model>,
    /// The scenario's `flange_frame`.
    pub flange: FrameId,
    /// The endoscope tip (`endoscope.T_flange_tip` on the flange).
    pub tip: FrameId,
    /// The camera, on its optical frame (`camera.T_flange_camera` on the
    /// flange).
    pub camera: PinholeCamera,
    /// The shaft, from the flange origin to the tip.
    pub shaft: Shaft,
    /// The trocar, base frame \[m\].
    pub trocar: Vector3<f64>,
}

impl Rig {
    /// Validates `scenario` ([`Scenario::validate`]), loads its URDF
    /// ([`Scenario::urdf_path`]), attaches the tip and camera frames, and
    /// checks `q0` against the model: 6 joints, each inside its limits.
    ///
    /// # Errors
    /// [`TrialError::Scenario`] naming the field (`urdf`, `flange_frame`
    /// not moved by any joint, `q0`, `targets` behind the camera at `q0`,
    /// ...); [`TrialError::Task`] if the camera refuses its intrinsics.
    pub fn new(scenario: &Scenario) -> Result<Self, TrialError> {
        scenario.validate()?;
        let model_error = |field| move |source| ScenarioError::Model { field, source };
        let mut model = Model::from_urdf_file(scenario.urdf_path()).map_err(model_error("urdf"))?;
        check_q0(&model, &scenario.q0)?;
        let flange = model
            .frame_id(&scenario.flange_frame)
            .map_err(model_error("flange_frame"))?;
        if !moved_by_a_joint(&model, flange) {
            return Err(ScenarioError::FlangeNotMoved {
                frame: scenario.flange_frame.clone(),
            }
            .into());
        }
        let tip = model
            .attach_frame("endoscope_tip", flange, scenario.flange_from_tip()?)
            .map_err(model_error("endoscope.T_flange_tip"))?;
        let cam_frame = model
            .attach_frame("camera", flange, scenario.flange_from_camera()?)
            .map_err(model_error("camera.T_flange_camera"))?;
        let c = &scenario.camera;
        let camera = PinholeCamera::new(cam_frame, c.fx, c.fy, c.cx, c.cy, c.width, c.height)?;
        let model = Arc::new(model);
        check_targets_in_front(scenario, &model, &camera)?;
        Ok(Self {
            model,
            flange,
            tip,
            camera,
            shaft: Shaft::new(FramePoint::origin(flange), FramePoint::origin(tip)),
            trocar: Vector3::from(scenario.trocar.p),
        })
    }
}

/// Whether some joint moves `frame` (a joint on its path to the base).
fn moved_by_a_joint(model: &Model, frame: FrameId) -> bool {
    let mut at = Some(frame);
    // Each step goes one frame up, so this ends within frame_count steps.
    for _ in 0..=model.frame_count() {
        let Some(f) = at else { return false };
        if matches!(model.frame_joint(f), Ok(Some(_))) {
            return true;
        }
        at = model.frame_parent(f).ok().flatten();
    }
    false
}

/// Every target is in front of the camera at `q0` (depth > 0), so the image
/// task can start on it.
fn check_targets_in_front(
    scenario: &Scenario,
    model: &Arc<Model>,
    camera: &PinholeCamera,
) -> Result<(), TrialError> {
    let mut state = KinematicState::new(model.clone());
    state.update(&scenario.q0)?;
    for (index, name) in scenario.targets.iter().enumerate() {
        let p = scenario.marker(name)?;
        let pose = state.frame_pose(camera.frame())?;
        let depth_m = pose.inverse_transform_point(&Point3::from(p)).z;
        if depth_m.is_nan() || depth_m <= 0.0 {
            return Err(ScenarioError::TargetBehindCamera {
                index,
                name: name.clone(),
                depth_m,
            }
            .into());
        }
    }
    Ok(())
}

/// `q0` has one entry per joint of a 6-joint model, each inside its limits.
fn check_q0(model: &Model, q0: &[f64]) -> Result<(), ScenarioError> {
    if model.dof() != JOINTS || model.nq() != JOINTS {
        return Err(ScenarioError::JointCount {
            expected: JOINTS,
            actual: model.dof(),
        });
    }
    if q0.len() != model.nq() {
        return Err(ScenarioError::WrongLength {
            field: "q0",
            expected: model.nq(),
            actual: q0.len(),
        });
    }
    let (lower, upper) = (model.lower_limits(), model.upper_limits());
    for (index, (name, &value)) in model.joint_names().zip(q0).enumerate() {
        let (lo, hi) = (lower[index], upper[index]);
        // Written so that NaN is refused too.
        if !(value >= lo && value <= hi) {
            return Err(ScenarioError::OutsideJointLimits {
                index,
                joint: name.to_owned(),
                value,
                lower: lo,
                upper: hi,
            });
        }
    }
    Ok(())
}

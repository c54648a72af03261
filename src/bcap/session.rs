//! Slave-mode streaming: joint targets in \[rad\] in, measured joints in \[rad\] out.
//!
//! [`SlaveSession::start`] follows the sequence of the protocol reference
//! (section 6): read the start pose (`HighCurJntEx`), `TakeArm [0, 1]`,
//! `Motor [1, 0]`, `slvChangeMode` with the chosen [`SlaveMode`], then
//! switch the client to the short slave-mode timeouts. Each
//! [`SlaveSession::command`] sends `slvMove` with a `VT_R8` array of 8
//! values \[deg\] (J1..J6, then 0 for J7 and J8) and returns the joints of
//! the reply. The send and receive formats are left at the controller
//! defaults (send 0: bare pose; receive 0x0002: bare J pose of 8 \[deg\]).
//!
//! A target outside the position limits, or farther from the previous
//! target than `velocity × period` allows, is refused with a typed error
//! before anything is sent; the session stays in slave mode. Any failed
//! call, or dropping the session, restores the client settings, sends
//! `slvChangeMode 0` and `GiveArm` (best effort). The motor is left on.
//! Leaving runs with the client's own restored timeouts, so against a
//! controller that has gone silent it can block for two calls' worth of them.

use std::time::Duration;

use super::client::{Client, ClientSettings, RobotHandle};
use super::error::{BcapError, SessionError};
use super::message::FuncId;
use super::variant::Variant;

/// Values in a J pose on the wire (J1..J8).
pub const J_POSE_LEN: usize = 8;

/// The slave mode word sent with `slvChangeMode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SlaveMode {
    /// 0x202: J pose, mode 2. slvMove blocks until the controller's next
    /// 8 ms cycle takes the target, so the loop needs no timer.
    SyncWait,
    /// 0x102: J pose, mode 1. The newest target overwrites the buffer and
    /// the reply returns at once; the caller paces the loop (any rate).
    Async,
}

impl SlaveMode {
    /// The `slvChangeMode` argument: 0x202 or 0x102.
    pub const fn word(self) -> i32 {
        match self {
            SlaveMode::SyncWait => 0x202,
            SlaveMode::Async => 0x102,
        }
    }
}

/// Joint position and velocity limits of the arm, one entry per joint.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmLimits {
    /// Lower position limits \[rad\].
    pub lower: Vec<f64>,
    /// Upper position limits \[rad\].
    pub upper: Vec<f64>,
    /// Velocity limits (symmetric) \[rad/s\].
    pub velocity: Vec<f64>,
}

impl ArmLimits {
    /// The Denso VS050 (6 joints), values as given in the project's robot data.
    // J6 is ±6.283185307 rad as specified, deliberately not `TAU`.
    #[allow(clippy::approx_constant)]
    pub fn vs050() -> ArmLimits {
        ArmLimits {
            lower: vec![
                -2.967059728,
                -2.094395102,
                -2.094395102,
                -4.71238898,
                -2.094395102,
                -6.283185307,
            ],
            upper: vec![
                2.967059728,
                2.094395102,
                2.635447171,
                4.71238898,
                2.094395102,
                6.283185307,
            ],
            velocity: vec![
                3.926990817,
                2.617993878,
                2.858325716,
                3.926990817,
                3.021688534,
                6.283185307,
            ],
        }
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.lower.len()
    }

    /// Checks lengths (1..=8, all equal), `lower < upper`, finite positive velocities.
    pub fn validate(&self) -> Result<(), SessionError> {
        let invalid = |reason| Err(SessionError::InvalidSettings { reason });
        let n = self.dof();
        if n == 0 || n > J_POSE_LEN {
            return invalid("limits must cover 1 to 8 joints");
        }
        if self.upper.len() != n || self.velocity.len() != n {
            return invalid("lower, upper and velocity limits differ in length");
        }
        let ordered = self
            .lower
            .iter()
            .zip(&self.upper)
            .all(|(lo, hi)| lo.is_finite() && hi.is_finite() && lo < hi);
        if !ordered {
            return invalid("position limits must be finite with lower < upper");
        }
        if !self.velocity.iter().all(|v| v.is_finite() && *v > 0.0) {
            return invalid("velocity limits must be finite and positive");
        }
        Ok(())
    }
}

/// How a [`SlaveSession`] runs.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionSettings {
    /// The slave mode to enter.
    pub mode: SlaveMode,
    /// Command period used for the step check \[s\]: at most
    /// `velocity × period` per joint between two targets. 8 ms (the RC8
    /// slave cycle) for [`SlaveMode::SyncWait`]; the caller's loop period
    /// for [`SlaveMode::Async`].
    pub period: Duration,
    /// Joint limits the targets are checked against.
    pub limits: ArmLimits,
    /// Receive timeout per slvMove transmission while in slave mode \[s\].
    /// ROS: 16 ms in sync modes, 8 ms otherwise. TCP does not retry, so
    /// over TCP a longer value is wiser.
    pub command_timeout: Duration,
    /// UDP transmissions per slvMove, first included (ROS: 3).
    pub command_attempts: u8,
    /// Absolute slack added to each step bound, for rounding \[rad\]. Default 1e-9.
    pub step_tolerance: f64,
}

impl SessionSettings {
    /// VS050 limits, the ROS slave-mode timeouts, period 8 ms.
    pub fn vs050(mode: SlaveMode) -> SessionSettings {
        let command_timeout = match mode {
            SlaveMode::SyncWait => Duration::from_millis(16),
            SlaveMode::Async => Duration::from_millis(8),
        };
        SessionSettings {
            mode,
            period: Duration::from_millis(8),
            limits: ArmLimits::vs050(),
            command_timeout,
            command_attempts: 3,
            step_tolerance: 1e-9,
        }
    }

    /// Checks the limits, a non-zero period and timeout, attempts in 1..=7.
    pub fn validate(&self) -> Result<(), SessionError> {
        self.limits.validate()?;
        let invalid = |reason| Err(SessionError::InvalidSettings { reason });
        if self.period.is_zero() || self.command_timeout.is_zero() {
            return invalid("period and command_timeout must be greater than zero");
        }
        if !(1..=7).contains(&self.command_attempts) {
            return invalid("command_attempts must be in 1..=7");
        }
        if !(self.step_tolerance.is_finite() && self.step_tolerance >= 0.0) {
            return invalid("step_tolerance must be finite and non-negative");
        }
        Ok(())
    }
}

/// An arm in slave mode, borrowed from its [`Client`] for the session's life.
#[derive(Debug)]
pub struct SlaveSession<'c> {
    client: &'c mut Client,
    robot: RobotHandle,
    settings: SessionSettings,
    /// `[hRobot, "slvMove", R8 × 8]`, reused every command \[deg\].
    move_args: [Variant; 3],
    /// Previous accepted target (the start pose at first) \[rad\].
    last_target: Vec<f64>,
    /// Joints of the last reply \[rad\].
    measured: Vec<f64>,
    saved_settings: Option<ClientSettings>,
    arm_taken: bool,
    in_slave_mode: bool,
    closed: bool,
}

impl<'c> SlaveSession<'c> {
    /// Reads the start pose, takes the arm, turns the motor on and enters slave mode.
    pub fn start(
        client: &'c mut Client,
        robot: RobotHandle,
        settings: SessionSettings,
    ) -> Result<SlaveSession<'c>, SessionError> {
        settings.validate()?;
        let dof = settings.limits.dof();
        let start = read_joints(client, robot, dof)?;
        client.robot_execute(robot, "TakeArm", Variant::I4Array(vec![0, 1]))?;
        let mut session = SlaveSession {
            client,
            robot,
            move_args: [
                Variant::I4(robot.0),
                Variant::Bstr("slvMove".into()),
                Variant::R8Array(vec![0.0; J_POSE_LEN]),
            ],
            last_target: start.clone(),
            measured: start,
            settings,
            saved_settings: None,
            arm_taken: true,
            in_slave_mode: false,
            closed: false,
        };
        // From here on an early return drops `session`, which gives the arm back.
        session.enter()?;
        Ok(session)
    }

    fn enter(&mut self) -> Result<(), SessionError> {
        let robot = self.robot;
        self.client
            .robot_execute(robot, "Motor", Variant::I4Array(vec![1, 0]))?;
        let mode = Variant::I4(self.settings.mode.word());
        self.client.robot_execute(robot, "slvChangeMode", mode)?;
        self.in_slave_mode = true;
        let saved = self.client.settings().clone();
        let slave = ClientSettings {
            receive_timeout: self.settings.command_timeout,
            udp_attempts: self.settings.command_attempts,
            ..saved.clone()
        };
        self.client.set_settings(slave)?;
        self.saved_settings = Some(saved);
        Ok(())
    }

    /// Sends one target \[rad\] and returns the measured joints of the reply \[rad\].
    ///
    /// Refused before sending (session unchanged): wrong length, non-finite
    /// values, a joint outside its limits, or a step above
    /// `velocity × period + step_tolerance` from the previous target.
    /// Any failure of the call itself leaves slave mode and closes the session.
    pub fn command(&mut self, target: &[f64]) -> Result<&[f64], SessionError> {
        if self.closed {
            return Err(SessionError::Closed);
        }
        self.check_target(target)?;
        if let Variant::R8Array(pose) = &mut self.move_args[2] {
            pose.fill(0.0);
            for (wire, q) in pose.iter_mut().zip(target) {
                *wire = q.to_degrees();
            }
        }
        let result = self
            .client
            .call(FuncId::RobotExecute, &self.move_args)
            .and_then(|reply| {
                joints_from(reply.value(), 0, &mut self.measured).ok_or(
                    BcapError::UnexpectedReply {
                        func: FuncId::RobotExecute,
                        expected: "slvMove: VT_R8 array of the J pose [deg]",
                    },
                )
            });
        if let Err(e) = result {
            let _ = self.leave();
            return Err(e.into());
        }
        self.last_target.copy_from_slice(target);
        Ok(&self.measured)
    }

    /// Joints of the last reply (the start pose before the first command) \[rad\].
    pub fn measured(&self) -> &[f64] {
        &self.measured
    }

    /// The last target sent (the start pose before the first command) \[rad\].
    pub fn last_target(&self) -> &[f64] {
        &self.last_target
    }

    /// The settings in force.
    pub fn settings(&self) -> &SessionSettings {
        &self.settings
    }

    /// False once the session has left slave mode.
    pub fn is_active(&self) -> bool {
        !self.closed
    }

    /// Leaves slave mode and gives the arm back, reporting the first failure.
    pub fn finish(mut self) -> Result<(), SessionError> {
        self.leave()
    }

    fn check_target(&self, target: &[f64]) -> Result<(), SessionError> {
        let limits = &self.settings.limits;
        if target.len() != limits.dof() {
            return Err(SessionError::JointCount {
                expected: limits.dof(),
                got: target.len(),
            });
        }
        let period = self.settings.period.as_secs_f64();
        for (joint, &value) in target.iter().enumerate() {
            if !value.is_finite() {
                return Err(SessionError::NotFinite { joint });
            }
            let (lower, upper) = (limits.lower[joint], limits.upper[joint]);
            if value < lower || value > upper {
                return Err(SessionError::JointLimit {
                    joint,
                    value,
                    lower,
                    upper,
                });
            }
            let step = (value - self.last_target[joint]).abs();
            let max_step = limits.velocity[joint] * period;
            if step > max_step + self.settings.step_tolerance {
                return Err(SessionError::JointStep {
                    joint,
                    step,
                    max_step,
                });
            }
        }
        Ok(())
    }

    /// Restores the client settings, `slvChangeMode 0`, `GiveArm`; idempotent.
    fn leave(&mut self) -> Result<(), SessionError> {
        self.closed = true;
        let mut first_error: Option<SessionError> = None;
        let mut note = |r: Result<(), BcapError>| {
            if let Err(e) = r {
                first_error.get_or_insert(e.into());
            }
        };
        if let Some(saved) = self.saved_settings.take() {
            note(self.client.set_settings(saved));
        }
        let robot = self.robot;
        if std::mem::take(&mut self.in_slave_mode) && self.client.is_connected() {
            let r = self
                .client
                .robot_execute(robot, "slvChangeMode", Variant::I4(0));
            note(r.map(drop));
        }
        if std::mem::take(&mut self.arm_taken) && self.client.is_connected() {
            let r = self.client.robot_execute(robot, "GiveArm", Variant::Empty);
            note(r.map(drop));
        }
        first_error.map_or(Ok(()), Err)
    }
}

impl Drop for SlaveSession<'_> {
    fn drop(&mut self) {
        let _ = self.leave();
    }
}

/// Reads the current joints with `HighCurJntEx` (R8 × 9: element 0, then
/// J1..J8 \[deg\], as the ROS driver reads it) \[rad\].
fn read_joints(
    client: &mut Client,
    robot: RobotHandle,
    dof: usize,
) -> Result<Vec<f64>, SessionError> {
    let value = client.robot_execute(robot, "HighCurJntEx", Variant::Empty)?;
    let mut joints = vec![0.0; dof];
    joints_from(Some(&value), 1, &mut joints).ok_or(BcapError::UnexpectedReply {
        func: FuncId::RobotExecute,
        expected: "HighCurJntEx: VT_R8 array of 9 [deg]",
    })?;
    Ok(joints)
}

/// Copies `out.len()` joints \[deg → rad\] from an R8 array, skipping `skip` leading values.
fn joints_from(value: Option<&Variant>, skip: usize, out: &mut [f64]) -> Option<()> {
    let values = value?.as_r8_slice()?.get(skip..skip + out.len())?;
    for (q, deg) in out.iter_mut().zip(values) {
        *q = deg.to_radians();
    }
    Some(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vs050_settings_match_their_docs() {
        let s = SessionSettings::vs050(SlaveMode::SyncWait);
        assert_eq!(s.period, Duration::from_millis(8));
        assert_eq!(s.command_timeout, Duration::from_millis(16));
        assert_eq!(s.command_attempts, 3);
        assert_eq!(s.step_tolerance, 1e-9);
        assert_eq!(
            SessionSettings::vs050(SlaveMode::Async).command_timeout,
            Duration::from_millis(8)
        );
        assert_eq!(SlaveMode::SyncWait.word(), 0x202);
        assert_eq!(SlaveMode::Async.word(), 0x102);
        assert!(s.validate().is_ok());
        assert_eq!(s.limits.dof(), 6);
        assert_eq!(s.limits.upper[2], 2.635447171);
    }

    #[test]
    fn inconsistent_limits_are_rejected() {
        let mut l = ArmLimits::vs050();
        l.velocity.pop();
        assert!(l.validate().is_err());
        let mut l = ArmLimits::vs050();
        l.lower[0] = l.upper[0];
        assert!(l.validate().is_err());
    }
}

//! Slave-mode streaming: joint targets in \[rad\] in, measured joints in \[rad\] out.
//!
//! [`SlaveSession::start`] follows the sequence of the protocol reference
//! (section 6): read the start pose (`HighCurJntEx`), set the formats
//! explicitly (`slvSendFormat 0`: bare pose; `slvRecvFormat` from
//! [`SessionSettings::recv_format`], so a controller left in another format
//! by an earlier client, e.g. the ROS driver's 0x0124, is put back),
//! `TakeArm [0, 1]`, `Motor [1, 0]`, `slvChangeMode` with the mode word of
//! [`SessionSettings::mode_word`], then switch the client to the short
//! slave-mode timeouts. Each [`SlaveSession::command`] sends `slvMove`
//! with a `VT_R8` array of 8 values \[deg\] (J1..J6, then 0 for J7 and J8)
//! and checks the reply against the receive format's layout.
//!
//! Modes (section 6.3, 6.5): [`SlaveMode::SyncWait`] (0x202) blocks each
//! command until the controller's next 8 ms cycle takes it, so the loop
//! runs at 125 Hz on an RC8 and needs no timer; [`SlaveMode::Async`]
//! (0x102) replies at once and the newest target wins, so the caller runs
//! its own rate (e.g. 500 Hz) and the controller still takes one target
//! per cycle; [`SlaveMode::Buffered`] (mode 0, 0x002) queues a few
//! targets, and a full queue is [`SessionError::BufferFull`]: the session
//! stays in slave mode and the caller tries again next cycle.
//!
//! A target outside the position limits, or farther from the previous
//! target than `velocity × period` allows, is refused with a typed error
//! before anything is sent; the session stays in slave mode. Any other
//! failed call closes the session at once; [`SlaveSession::finish`] or
//! dropping the session then restores the client settings and sends
//! `slvChangeMode 0` and `GiveArm`, all within
//! [`SessionSettings::cleanup_budget`] (default 1 s, over TCP and UDP:
//! [`Client::set_call_deadline`]). A controller that refuses a slvMove is
//! recovered when [`SessionSettings::recovery`] asks for it (ClearError,
//! Motor on, slvChangeMode, as the ROS driver does). The motor is left on.
//!
//! Time to report a silent controller: the failing [`SlaveSession::command`]
//! returns after `command_timeout × command_attempts` on UDP and
//! `command_timeout` on TCP (in 0x202 the reply also waits up to one
//! cycle, within that timeout); the clean-up after it takes at most
//! `cleanup_budget`.

use std::time::{Duration, Instant};

use super::client::{Client, ClientSettings, ControllerHandle, RobotHandle, Transport};
use super::error::{BcapError, SessionError};
use super::message::{FuncId, Hresult, Reply};
use super::variant::Variant;
use nalgebra::Isometry3;

/// Values in a J pose on the wire (J1..J8).
pub const J_POSE_LEN: usize = 8;

/// Receive-format bits a session can parse besides the pose kind:
/// timestamp 0x0010, HandIO 0x0020, motor current 0x0040, MiniIO 0x0100.
pub const RECV_FORMAT_EXTRAS: i32 = 0x0010 | 0x0020 | 0x0040 | 0x0100;

/// How the controller takes slave targets (the mode bits of the
/// `slvChangeMode` word; the session always sends J poses).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SlaveMode {
    /// Mode 2, 0x202 with a J pose: slvMove blocks until the controller's
    /// next cycle (8 ms on an RC8) takes the target, so the loop needs no
    /// timer and runs at the controller's rate.
    SyncWait,
    /// Mode 1, 0x102 with a J pose: the newest target overwrites the
    /// buffer and the reply returns at once; the caller paces the loop
    /// (any rate; the controller still takes one target per cycle).
    Async,
    /// Mode 0, 0x002 with a J pose: the controller queues a few targets
    /// (3 in Denso's samples) and answers `E_BUF_FULL` when full
    /// ([`SessionError::BufferFull`]); replies return at once.
    Buffered,
}

impl SlaveMode {
    /// The mode bits: 0x200, 0x100 or 0x000.
    pub const fn bits(self) -> i32 {
        match self {
            SlaveMode::SyncWait => 0x200,
            SlaveMode::Async => 0x100,
            SlaveMode::Buffered => 0x000,
        }
    }

    /// The `slvChangeMode` word with a J pose: 0x202, 0x102 or 0x002.
    pub const fn word(self) -> i32 {
        self.bits() | 0x2
    }

    /// The mode for a word with a J pose (0x202, 0x102, 0x002).
    pub const fn from_word(word: i32) -> Option<SlaveMode> {
        match word {
            0x202 => Some(SlaveMode::SyncWait),
            0x102 => Some(SlaveMode::Async),
            0x002 => Some(SlaveMode::Buffered),
            _ => None,
        }
    }
}

/// What a slvMove target is (the `slvChangeMode` word's low nibble).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseType {
    /// 2: joints J1..J8 \[deg\] on the wire; [`SlaveSession::command`].
    J,
    /// 1: X, Y, Z \[mm\], RX, RY, RZ \[deg\], figure;
    /// [`SlaveSession::command_pose`]. The angles are read as
    /// `Rz(RZ) Ry(RY) Rx(RX)` [?]: the protocol notes do not define them.
    P,
    /// 3: X, Y, Z \[mm\], O vector (flange y axis), A vector (flange z
    /// axis), figure; [`SlaveSession::command_pose`].
    T,
}

impl PoseType {
    /// The low nibble of the mode word: 2, 1 or 3.
    pub const fn code(self) -> i32 {
        match self {
            PoseType::J => 2,
            PoseType::P => 1,
            PoseType::T => 3,
        }
    }

    /// Values in a target of this type on the wire: 8, 7 or 10.
    pub const fn values(self) -> usize {
        match self {
            PoseType::J => J_POSE_LEN,
            PoseType::P => 7,
            PoseType::T => 10,
        }
    }
}

/// What a session does when the controller refuses a slvMove.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recovery {
    /// Leave slave mode, give the arm back and close (the default).
    Off,
    /// Leave slave mode, then run the ROS driver's recovery: Controller
    /// Execute `ClearError`, `Motor [1, 0]`, read the pose
    /// (`HighCurJntEx`), `slvChangeMode` again; the command returns
    /// [`SessionError::Recovered`] and the session stays open.
    Reenter {
        /// The controller the robot belongs to (for ClearError).
        controller: ControllerHandle,
    },
}

/// What a session has done so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SessionStats {
    /// slvMoves the controller accepted.
    pub commands: u64,
    /// Mode 0 slvMoves answered `E_BUF_FULL`.
    pub buffer_full: u64,
    /// slvMoves the controller refused with another code.
    pub controller_errors: u64,
    /// Recoveries run to the end ([`Recovery::Reenter`]).
    pub recoveries: u64,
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
    /// slave cycle) for [`SlaveMode::SyncWait`] and [`SlaveMode::Buffered`];
    /// the caller's loop period for [`SlaveMode::Async`].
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
    /// The `slvRecvFormat` the session sets on entry; the layout of every
    /// slvMove reply is checked against it. Pose kind 2 (J), 4 (P then J) or
    /// 5 (T then J), optionally with [`RECV_FORMAT_EXTRAS`] bits. Default
    /// 0x0002 (bare J pose). [`SlaveSession::measured_pose`] holds the P
    /// or T part, [`SlaveSession::timestamp`] the timestamp.
    pub recv_format: i32,
    /// Longest the whole clean-up after a fault or at the end may take
    /// (`slvChangeMode 0`, `GiveArm`, over TCP or UDP) \[s\]. Default 1 s.
    pub cleanup_budget: Duration,
    /// What to do when the controller refuses a slvMove. Default [`Recovery::Off`].
    pub recovery: Recovery,
    /// Longest a recovery may take (Motor on can be slow; heartbeats keep
    /// it alive within this) \[s\]. Default 5 s.
    pub recovery_budget: Duration,
    /// What slvMove targets are. Default [`PoseType::J`].
    pub pose: PoseType,
    /// The figure (arm configuration code) sent with P and T targets.
    /// Default 0 [?]: the simulator ignores it; a real arm needs the figure
    /// of its current configuration.
    pub figure: i32,
}

impl SessionSettings {
    /// VS050 limits, the ROS slave-mode timeouts (16 ms for 0x202, 8 ms
    /// otherwise, 3 UDP attempts), period 8 ms, receive format 0x0002,
    /// clean-up budget 1 s, no recovery, recovery budget 5 s.
    pub fn vs050(mode: SlaveMode) -> SessionSettings {
        let command_timeout = match mode {
            SlaveMode::SyncWait => Duration::from_millis(16),
            SlaveMode::Async | SlaveMode::Buffered => Duration::from_millis(8),
        };
        SessionSettings {
            mode,
            period: Duration::from_millis(8),
            limits: ArmLimits::vs050(),
            command_timeout,
            command_attempts: 3,
            step_tolerance: 1e-9,
            recv_format: 0x0002,
            cleanup_budget: Duration::from_secs(1),
            recovery: Recovery::Off,
            recovery_budget: Duration::from_secs(5),
            pose: PoseType::J,
            figure: 0,
        }
    }

    /// The `slvChangeMode` word: `mode.bits() | pose.code()` (0x202 for
    /// 0x200 with a J pose).
    pub fn mode_word(&self) -> i32 {
        self.mode.bits() | self.pose.code()
    }

    /// Checks the limits, a non-zero period, timeout and budgets, attempts
    /// in 1..=7, a receive format the session can parse.
    pub fn validate(&self) -> Result<(), SessionError> {
        self.limits.validate()?;
        let invalid = |reason| Err(SessionError::InvalidSettings { reason });
        if self.period.is_zero() || self.command_timeout.is_zero() {
            return invalid("period and command_timeout must be greater than zero");
        }
        if self.cleanup_budget.is_zero() || self.recovery_budget.is_zero() {
            return invalid("cleanup_budget and recovery_budget must be greater than zero");
        }
        if !(1..=7).contains(&self.command_attempts) {
            return invalid("command_attempts must be in 1..=7");
        }
        if !(self.step_tolerance.is_finite() && self.step_tolerance >= 0.0) {
            return invalid("step_tolerance must be finite and non-negative");
        }
        if ReplyLayout::of(self.recv_format).is_none() {
            return invalid(
                "recv_format must be pose kind 2, 4 or 5 (with J) plus timestamp/HandIO/current/MiniIO bits",
            );
        }
        Ok(())
    }
}

/// Where the joints and the rest sit in a slvMove reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ReplyLayout {
    /// Values in the pose array (8, 15 or 18).
    pose_len: usize,
    /// Index of J1 in it (0, 7 or 10).
    joints_at: usize,
    timestamp: bool,
    /// VARIANT-array elements after the pose (MiniIO, HandIO, current).
    extras: usize,
}

impl ReplyLayout {
    fn of(format: i32) -> Option<ReplyLayout> {
        if format & !(0xF | RECV_FORMAT_EXTRAS) != 0 {
            return None;
        }
        let (pose_len, joints_at) = match format & 0xF {
            2 => (J_POSE_LEN, 0),
            4 => (7 + J_POSE_LEN, 7),
            5 => (10 + J_POSE_LEN, 10),
            _ => return None,
        };
        let extras = [0x0020, 0x0040, 0x0100]
            .iter()
            .filter(|b| format & **b != 0)
            .count();
        Some(ReplyLayout {
            pose_len,
            joints_at,
            timestamp: format & 0x0010 != 0,
            extras,
        })
    }

    fn bare(self) -> bool {
        !self.timestamp && self.extras == 0
    }

    /// Fills joints \[rad\], the P/T part (wire units) and the timestamp
    /// from `value`; `None` if the layout differs. Allocates nothing once
    /// `pose` has room for 10 values.
    fn read(
        self,
        value: Option<&Variant>,
        joints: &mut [f64],
        pose: &mut Vec<f64>,
        timestamp: &mut Option<i64>,
    ) -> Option<()> {
        let value = value?;
        let values = if self.bare() {
            value.as_r8_slice()?
        } else {
            let Variant::VariantArray(items) = value else {
                return None;
            };
            if items.len() != usize::from(self.timestamp) + 1 + self.extras {
                return None;
            }
            if self.timestamp {
                *timestamp = Some(match items[0] {
                    Variant::I4(t) => i64::from(t),
                    Variant::Ui4(t) => i64::from(t),
                    Variant::I8(t) => t,
                    _ => return None,
                });
            }
            items[usize::from(self.timestamp)].as_r8_slice()?
        };
        if values.len() != self.pose_len {
            return None;
        }
        let degrees = values.get(self.joints_at..self.joints_at + joints.len())?;
        for (q, deg) in joints.iter_mut().zip(degrees) {
            *q = deg.to_radians();
        }
        pose.clear();
        pose.extend_from_slice(&values[..self.joints_at]);
        Some(())
    }
}

/// An arm in slave mode, borrowed from its [`Client`] for the session's life.
#[derive(Debug)]
pub struct SlaveSession<'c> {
    client: &'c mut Client,
    robot: RobotHandle,
    settings: SessionSettings,
    layout: ReplyLayout,
    /// `[hRobot, "slvMove", R8 × 8]`, reused every command \[deg\].
    move_args: [Variant; 3],
    /// The last slvMove reply, decoded in place every command.
    reply: Reply,
    /// Previous accepted target (the start pose at first) \[rad\].
    last_target: Vec<f64>,
    /// Joints of the last reply \[rad\].
    measured: Vec<f64>,
    /// P or T part of the last reply (wire units: mm, deg or unit vectors).
    measured_pose: Vec<f64>,
    timestamp: Option<i64>,
    stats: SessionStats,
    saved_settings: Option<ClientSettings>,
    arm_taken: bool,
    in_slave_mode: bool,
    closed: bool,
}

impl<'c> SlaveSession<'c> {
    /// Reads the start pose, sets the send and receive formats, takes the
    /// arm, turns the motor on and enters slave mode.
    pub fn start(
        client: &'c mut Client,
        robot: RobotHandle,
        settings: SessionSettings,
    ) -> Result<SlaveSession<'c>, SessionError> {
        settings.validate()?;
        let layout =
            ReplyLayout::of(settings.recv_format).ok_or(SessionError::InvalidSettings {
                reason: "recv_format",
            })?;
        let dof = settings.limits.dof();
        let start = read_joints(client, robot, dof)?;
        client.robot_execute(robot, "slvSendFormat", Variant::I4(0))?;
        client.robot_execute(robot, "slvRecvFormat", Variant::I4(settings.recv_format))?;
        client.robot_execute(robot, "TakeArm", Variant::I4Array(vec![0, 1]))?;
        let mut session = SlaveSession {
            client,
            robot,
            layout,
            move_args: [
                Variant::I4(robot.0),
                Variant::Bstr("slvMove".into()),
                Variant::R8Array(vec![0.0; settings.pose.values()]),
            ],
            reply: Reply {
                serial: 0,
                reserved: 0,
                hresult: Hresult::S_OK,
                args: Vec::with_capacity(1),
            },
            last_target: start.clone(),
            measured: start,
            measured_pose: Vec::with_capacity(10),
            timestamp: None,
            stats: SessionStats::default(),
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
        self.change_mode()
    }

    /// slvChangeMode with the mode word, then the short slave timeouts.
    fn change_mode(&mut self) -> Result<(), SessionError> {
        let word = Variant::I4(self.settings.mode_word());
        self.client
            .robot_execute(self.robot, "slvChangeMode", word)?;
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
    /// In 0x202 the reply comes when the controller's cycle takes the
    /// target and carries the pose then; in 0x102 and mode 0 it comes at
    /// once with the pose before the target is consumed (the controller
    /// lags by up to a cycle).
    ///
    /// Refused before sending (session unchanged): wrong length, non-finite
    /// values, a joint outside its limits, or a step above
    /// `velocity × period + step_tolerance` from the previous target.
    /// Mode 0 and a full buffer: [`SessionError::BufferFull`], the session
    /// stays in slave mode and the target counts as not sent. A reply whose
    /// layout is not the receive format's, a link failure, or a controller
    /// error closes the session and returns at once (so a silent controller
    /// is reported after `command_timeout`, times the attempts on UDP),
    /// unless [`Recovery::Reenter`] brings it back
    /// ([`SessionError::Recovered`]); the clean-up (slvChangeMode 0,
    /// GiveArm) then runs in [`SlaveSession::finish`] or on drop, within
    /// the clean-up budget. Allocates nothing.
    pub fn command(&mut self, target: &[f64]) -> Result<&[f64], SessionError> {
        if self.closed {
            return Err(SessionError::Closed);
        }
        if self.settings.pose != PoseType::J {
            return Err(SessionError::InvalidSettings {
                reason: "command takes joints: this session sends P or T poses (command_pose)",
            });
        }
        self.check_target(target)?;
        if let Variant::R8Array(pose) = &mut self.move_args[2] {
            pose.fill(0.0);
            for (wire, q) in pose.iter_mut().zip(target) {
                *wire = q.to_degrees();
            }
        }
        self.send()?;
        self.last_target.copy_from_slice(target);
        Ok(&self.measured)
    }

    /// Sends one flange pose in the robot's base frame (\[m\]) as a P or T
    /// target ([`SessionSettings::pose`]) and returns the measured joints of
    /// the reply \[rad\]. Only finiteness is checked here; the controller
    /// checks the joint step the pose implies. Errors and modes as
    /// [`SlaveSession::command`]. Allocates nothing.
    pub fn command_pose(&mut self, flange: &Isometry3<f64>) -> Result<&[f64], SessionError> {
        if self.closed {
            return Err(SessionError::Closed);
        }
        let figure = self.settings.figure;
        let kind = self.settings.pose;
        let Variant::R8Array(pose) = &mut self.move_args[2] else {
            return Err(SessionError::Closed);
        };
        match kind {
            PoseType::J => {
                return Err(SessionError::InvalidSettings {
                    reason: "command_pose needs a P or T session (SessionSettings::pose)",
                });
            }
            PoseType::P => pose.copy_from_slice(&super::pose::to_p(flange, figure)),
            PoseType::T => pose.copy_from_slice(&super::pose::to_t(flange, figure)),
        }
        if let Some(joint) = pose.iter().position(|v| !v.is_finite()) {
            return Err(SessionError::NotFinite { joint });
        }
        self.send()?;
        self.last_target.copy_from_slice(&self.measured);
        Ok(&self.measured)
    }

    /// Sends the slvMove in `move_args` and reads the reply.
    fn send(&mut self) -> Result<(), SessionError> {
        let result = self
            .client
            .call_into(FuncId::RobotExecute, &self.move_args, &mut self.reply);
        match result {
            Ok(()) => {
                let parsed = self.layout.read(
                    self.reply.value(),
                    &mut self.measured,
                    &mut self.measured_pose,
                    &mut self.timestamp,
                );
                if parsed.is_none() {
                    self.closed = true;
                    return Err(BcapError::UnexpectedReply {
                        func: FuncId::RobotExecute,
                        expected: "slvMove: the layout of the receive format set on entry",
                    }
                    .into());
                }
            }
            Err(BcapError::Controller { hresult, .. })
                if hresult == Hresult::E_BUF_FULL && self.settings.mode == SlaveMode::Buffered =>
            {
                self.stats.buffer_full += 1;
                return Err(SessionError::BufferFull);
            }
            Err(BcapError::Controller { func, hresult }) => {
                self.stats.controller_errors += 1;
                if let Recovery::Reenter { controller } = self.settings.recovery {
                    if self.recover(controller).is_ok() {
                        self.stats.recoveries += 1;
                        return Err(SessionError::Recovered { hresult });
                    }
                }
                self.closed = true;
                return Err(BcapError::Controller { func, hresult }.into());
            }
            Err(e) => {
                self.closed = true;
                return Err(e.into());
            }
        }
        self.stats.commands += 1;
        Ok(())
    }

    /// Joints of the last reply (the start pose before the first command) \[rad\].
    pub fn measured(&self) -> &[f64] {
        &self.measured
    }

    /// The P (7 values: X, Y, Z \[mm\], RX, RY, RZ \[deg\], figure) or T (10
    /// values: X, Y, Z \[mm\], O and A unit vectors, figure) part of the
    /// last reply, as on the wire; empty for receive formats without one.
    pub fn measured_pose(&self) -> &[f64] {
        &self.measured_pose
    }

    /// The controller's timestamp in the last reply (receive-format bit
    /// 0x0010; \[ms\] unless the controller was set to µs), if any.
    pub fn timestamp(&self) -> Option<i64> {
        self.timestamp
    }

    /// The last target sent (the start pose before the first command;
    /// for P and T sessions, the measured joints of the last reply) \[rad\].
    pub fn last_target(&self) -> &[f64] {
        &self.last_target
    }

    /// The settings in force.
    pub fn settings(&self) -> &SessionSettings {
        &self.settings
    }

    /// Counts of accepted, buffer-full and refused commands and of recoveries.
    pub fn stats(&self) -> SessionStats {
        self.stats
    }

    /// False once the session has left slave mode.
    pub fn is_active(&self) -> bool {
        !self.closed
    }

    /// Leaves slave mode and gives the arm back (within the clean-up
    /// budget), reporting the first failure.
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

    /// Runs `f` with every call bounded by `budget` from now (or an earlier
    /// deadline already set), then restores the previous deadline.
    fn within<T>(&mut self, budget: Duration, f: impl FnOnce(&mut Self) -> T) -> T {
        let previous = self.client.call_deadline();
        let deadline = Instant::now() + budget;
        let bounded = previous.map_or(deadline, |p| p.min(deadline));
        self.client.set_call_deadline(Some(bounded));
        let out = f(self);
        self.client.set_call_deadline(previous);
        out
    }

    /// Restores the client's own settings (slave-mode timeouts off).
    fn restore_settings(&mut self) -> Result<(), BcapError> {
        match self.saved_settings.take() {
            Some(saved) => self.client.set_settings(saved),
            None => Ok(()),
        }
    }

    /// The ROS driver's recovery after a refused slvMove: slvChangeMode 0,
    /// ClearError, Motor on, read the pose, slvChangeMode again.
    fn recover(&mut self, controller: ControllerHandle) -> Result<(), SessionError> {
        let budget = self.settings.recovery_budget;
        self.within(budget, |s| {
            s.restore_settings()?;
            let robot = s.robot;
            // The controller has left slave mode already; say so anyway.
            let _ = s
                .client
                .robot_execute(robot, "slvChangeMode", Variant::I4(0));
            s.in_slave_mode = false;
            s.client
                .controller_execute(controller, "ClearError", Variant::Empty)?;
            s.client
                .robot_execute(robot, "Motor", Variant::I4Array(vec![1, 0]))?;
            let dof = s.settings.limits.dof();
            let joints = read_joints(s.client, robot, dof)?;
            s.change_mode()?;
            s.last_target.copy_from_slice(&joints);
            s.measured.copy_from_slice(&joints);
            Ok(())
        })
    }

    /// Restores the client settings, `slvChangeMode 0`, `GiveArm`, all
    /// within the clean-up budget; idempotent.
    fn leave(&mut self) -> Result<(), SessionError> {
        self.closed = true;
        let budget = self.settings.cleanup_budget;
        self.within(budget, |s| {
            let mut first_error: Option<SessionError> = None;
            let mut note = |r: Result<(), BcapError>| {
                if let Err(e) = r {
                    first_error.get_or_insert(e.into());
                }
            };
            note(s.restore_settings());
            // Share the budget between the calls and their UDP attempts, so
            // each call and each retry gets its turn within it.
            let own = s.client.settings().clone();
            let calls = u32::from(s.in_slave_mode) + u32::from(s.arm_taken);
            let attempts = match s.client.transport() {
                Transport::Udp => u32::from(own.udp_attempts),
                Transport::Tcp => 1,
            };
            let share = (budget / (calls * attempts).max(1)).max(Duration::from_millis(1));
            if share < own.receive_timeout && s.client.is_connected() {
                let shared = ClientSettings {
                    receive_timeout: share,
                    ..own.clone()
                };
                note(s.client.set_settings(shared));
            }
            let robot = s.robot;
            if std::mem::take(&mut s.in_slave_mode) && s.client.is_connected() {
                let r = s
                    .client
                    .robot_execute(robot, "slvChangeMode", Variant::I4(0));
                note(r.map(drop));
            }
            if std::mem::take(&mut s.arm_taken) && s.client.is_connected() {
                let r = s.client.robot_execute(robot, "GiveArm", Variant::Empty);
                note(r.map(drop));
            }
            if s.client.settings() != &own {
                note(s.client.set_settings(own));
            }
            first_error.map_or(Ok(()), Err)
        })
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
    let values =
        value
            .as_r8_slice()
            .and_then(|v| v.get(1..1 + dof))
            .ok_or(BcapError::UnexpectedReply {
                func: FuncId::RobotExecute,
                expected: "HighCurJntEx: VT_R8 array of 9 [deg]",
            })?;
    Ok(values.iter().map(|d| d.to_radians()).collect())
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
        assert_eq!(SlaveMode::Buffered.word(), 0x002);
        assert_eq!(s.recv_format, 0x0002);
        assert_eq!(s.cleanup_budget, Duration::from_secs(1));
        assert_eq!(s.recovery, Recovery::Off);
        assert_eq!(s.recovery_budget, Duration::from_secs(5));
        assert_eq!(
            SessionSettings::vs050(SlaveMode::Buffered).command_timeout,
            Duration::from_millis(8)
        );
        assert!(s.validate().is_ok());
        assert_eq!(s.limits.dof(), 6);
        assert_eq!(s.limits.upper[2], 2.635447171);
    }

    #[test]
    fn reply_layouts_follow_the_receive_format() {
        let mut q = [0.0; 6];
        let (mut pose, mut ts) = (Vec::new(), None);
        let bare = ReplyLayout::of(0x0002).unwrap();
        let j: Vec<f64> = (0..8).map(f64::from).collect();
        assert!(
            bare.read(
                Some(&Variant::R8Array(j.clone())),
                &mut q,
                &mut pose,
                &mut ts
            )
            .is_some()
        );
        assert_eq!(q[5], 5f64.to_radians());
        // 0x0124 (ROS): [P7 + J8, MiniIO, HandIO].
        let ros = ReplyLayout::of(0x0124).unwrap();
        let mut pj: Vec<f64> = vec![100.0; 7];
        pj.extend(&j);
        let v = Variant::VariantArray(vec![Variant::R8Array(pj), Variant::I4(0), Variant::I4(0)]);
        assert!(ros.read(Some(&v), &mut q, &mut pose, &mut ts).is_some());
        assert_eq!((pose.len(), q[1]), (7, 1f64.to_radians()));
        // The same reply read with the bare layout is refused, and back.
        assert!(bare.read(Some(&v), &mut q, &mut pose, &mut ts).is_none());
        assert!(
            ros.read(Some(&Variant::R8Array(j)), &mut q, &mut pose, &mut ts)
                .is_none()
        );
        assert!(ReplyLayout::of(0x0001).is_none(), "no J part");
        assert!(ReplyLayout::of(0x0202).is_none(), "UserIO");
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

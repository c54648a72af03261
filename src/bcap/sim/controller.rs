//! The simulated RC8 + VS050 as a pure state machine: [`Controller::handle`]
//! takes a request and the controller clock and returns the reply with the
//! time at which it may leave. Nothing here reads a clock, sleeps or
//! touches a socket, so every timing rule is testable with a fake clock;
//! [`super::SimController`] is the socket transport around it.
//!
//! Time is the controller clock: a [`Duration`] since the controller
//! started. Slave cycles end at whole multiples of [`SimSettings::cycle`].
//! The model is brought up to date lazily, at each request and at
//! [`Controller::status`]: every cycle boundary passed since the last call
//! is processed in order (consume a target, or count a starved cycle and
//! raise the late-command error once the deadline has passed).

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use std::time::Duration;

use nalgebra::{Isometry3, Matrix6, Vector6};

use super::super::message::{FuncId, Hresult, Reply, Request};
use super::super::pose;
use super::super::session::{ArmLimits, J_POSE_LEN, RECV_FORMAT_EXTRAS};
use super::super::variant::Variant;
use crate::model::{FrameId, KinematicState, Model};

/// The controller handle the simulator hands out.
pub const CONTROLLER_HANDLE: i32 = 1;
/// The robot handle the simulator hands out.
pub const ROBOT_HANDLE: i32 = 2;
/// Handle of the controller variable `@ERROR_CODE` (VT_I4: the latched
/// error's HRESULT, 0 when none).
pub const ERROR_CODE_VARIABLE: i32 = 10;
/// Handle of the robot variable `@CURRENT_ANGLE` (VT_R8 array of 8 \[deg\]).
pub const CURRENT_ANGLE_VARIABLE: i32 = 11;
/// Handle of the robot variable `@SERVO_ON` (VT_BOOL; writing TRUE turns
/// the motor on, as the ROS driver does).
pub const SERVO_ON_VARIABLE: i32 = 12;
/// Smallest accepted `WDT` heartbeat period (Denso: 80 ms) \[s\].
pub const MIN_WDT: Duration = Duration::from_millis(80);
/// Send-format bits the simulator accepts: HandIO 0x0020, MiniIO 0x0100.
pub const SEND_FORMAT_BITS: i32 = 0x0020 | 0x0100;

/// The VS050 model the simulator computes P and T poses with.
const VS050_URDF: &str = include_str!("../../../data/vs050.urdf");

/// How the simulated controller behaves.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSettings {
    /// Controller slave cycle \[s\]. Default 8 ms (RC8).
    pub cycle: Duration,
    /// Longest time without a new slvMove, measured at a cycle that finds
    /// no target to consume, before the late-command error 0x84201482 \[s\].
    /// The RC8's real deadline is undocumented; the default 200 ms is
    /// lenient so loaded CI machines do not trip it.
    pub late_command_deadline: Duration,
    /// Mode 0 (buffered): targets the controller queues before answering
    /// `E_BUF_FULL`. Default 3 (Denso's samples say 3 buffers).
    pub buffer_len: usize,
    /// Joint limits of the simulated arm. Default [`ArmLimits::vs050`].
    pub limits: ArmLimits,
    /// Joints at start-up \[rad\]. Default all zero (inside the VS050 limits).
    pub initial_joints: Vec<f64>,
    /// How long `Motor` on takes \[s\]; with `WDT` set, heartbeats are sent
    /// meanwhile. Default 0.
    pub motor_on_delay: Duration,
    /// Slack on the per-cycle step bound \[deg\]. Default 1e-6.
    pub step_tolerance_deg: f64,
    /// The receive format the controller starts in (as an earlier client
    /// may have left it). Default 0x0002 (bare J pose).
    pub initial_recv_format: i32,
    /// Provider names Controller_Connect accepts (any case). Default
    /// `["CaoProv.DENSO.VRC"]` only, so a client with another name fails.
    pub providers: Vec<String>,
    /// TCP clients served at once (Denso's server library: 20); more are
    /// closed at once.
    pub max_tcp_clients: usize,
    /// A TCP frame must arrive whole within this time of its first byte,
    /// or the connection is closed \[s\]. Default 1 s.
    pub frame_timeout: Duration,
    /// A TCP connection with no bytes for this long is closed \[s\].
    /// Default 60 s (Denso's server relies on TCP keep-alive, 2 h).
    pub idle_timeout: Duration,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            cycle: Duration::from_millis(8),
            late_command_deadline: Duration::from_millis(200),
            buffer_len: 3,
            limits: ArmLimits::vs050(),
            initial_joints: vec![0.0; 6],
            motor_on_delay: Duration::ZERO,
            step_tolerance_deg: 1e-6,
            initial_recv_format: 0x0002,
            providers: vec!["CaoProv.DENSO.VRC".into()],
            max_tcp_clients: 20,
            frame_timeout: Duration::from_secs(1),
            idle_timeout: Duration::from_secs(60),
        }
    }
}

/// Simulator settings that cannot work together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A setting is out of range or inconsistent.
    #[error("invalid simulator settings: {reason}")]
    InvalidSettings {
        /// What is wrong.
        reason: &'static str,
    },
}

impl SimSettings {
    /// Checks the limits, one initial joint per limit, non-zero cycle and
    /// timeouts, a buffer of 1 to 64, a receive format the simulator models
    /// and at least one provider.
    pub fn validate(&self) -> Result<(), SimError> {
        let invalid = |reason| Err(SimError::InvalidSettings { reason });
        if self.limits.validate().is_err() {
            return invalid("inconsistent joint limits");
        }
        if self.initial_joints.len() != self.limits.dof() {
            return invalid("initial_joints must have one value per joint");
        }
        if self.cycle.is_zero() || self.frame_timeout.is_zero() || self.idle_timeout.is_zero() {
            return invalid("cycle, frame_timeout and idle_timeout must be greater than zero");
        }
        if !(1..=64).contains(&self.buffer_len) {
            return invalid("buffer_len must be in 1..=64");
        }
        if RecvLayout::parse(self.initial_recv_format).is_none() {
            return invalid("initial_recv_format is not a receive format the simulator models");
        }
        if self.providers.is_empty() || self.max_tcp_clients == 0 {
            return invalid("providers and max_tcp_clients must not be empty or zero");
        }
        Ok(())
    }
}

/// One TCP connection or UDP peer, as the transport tells the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ConnId(pub u64);

/// What [`Controller::handle`] answers.
#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    /// The reply frame (serial copied from the request).
    pub reply: Reply,
    /// Controller time at which the reply may be sent \[s\]: the request's
    /// own time, or later for a slvMove in 0x202 (the next cycle) or a slow
    /// Motor on.
    pub release_at: Duration,
    /// While the reply is held, send `S_EXECUTING` heartbeats this often
    /// (the connection's `WDT` option) \[s\].
    pub heartbeat: Option<Duration>,
}

/// A snapshot of the simulated controller.
#[derive(Debug, Clone, PartialEq)]
pub struct SimStatus {
    /// Measured joints J1..J(dof) \[rad\].
    pub joints: Vec<f64>,
    /// Motor power.
    pub motor_on: bool,
    /// Some client holds the arm.
    pub arm_taken: bool,
    /// The slave mode word in force, if in slave mode.
    pub slave_mode: Option<i32>,
    /// The latched controller error (`@ERROR_CODE`), cleared by ClearError.
    pub error_code: Option<Hresult>,
    /// The receive format in force (slvRecvFormat).
    pub recv_format: i32,
    /// Requests executed (UDP retransmissions answered from cache excluded).
    pub requests_executed: u64,
    /// slvMove targets accepted.
    pub targets_received: u64,
    /// Targets the controller's cycles consumed (moved the arm to).
    pub targets_consumed: u64,
    /// 0x102 targets overwritten by a newer one before a cycle took them.
    pub targets_dropped: u64,
    /// Mode 0 slvMoves answered `E_BUF_FULL`.
    pub buffer_full: u64,
    /// Slave cycles run.
    pub cycles: u64,
    /// Slave cycles that found no new target (the arm held its pose).
    pub starved_cycles: u64,
    /// Slave-mode errors raised (late command, step too large, bad pose).
    pub slave_errors: u64,
    /// TCP connections accepted so far (transport figure).
    pub tcp_connections: u64,
    /// TCP connections that have ended and been cleaned up (transport figure).
    pub tcp_connections_closed: u64,
    /// Frames answered `E_INVALIDPACKET` or dropped as malformed (transport figure).
    pub malformed_frames: u64,
    /// TCP connections closed for a frame or idle timeout (transport figure).
    pub timed_out_connections: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// Mode 0 (0x00n): queue of `buffer_len`, `E_BUF_FULL` when full.
    Buffered,
    /// Mode 1 (0x10n): one buffer, newest wins, reply at once.
    Async,
    /// Mode 2 (0x20n): reply at the cycle that takes the target.
    SyncWait,
}

/// Pose type of the slvMove argument (the mode word's low nibble).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PoseKind {
    P,
    J,
    T,
}

impl PoseKind {
    fn len(self) -> usize {
        match self {
            PoseKind::P => 7,
            PoseKind::J => J_POSE_LEN,
            PoseKind::T => 10,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Queued {
    joints_deg: [f64; J_POSE_LEN],
    arrived: Duration,
    /// 0x202: the cycle boundary that takes it.
    boundary: u64,
}

#[derive(Debug)]
struct Slave {
    word: i32,
    kind: Kind,
    pose: PoseKind,
    /// Index of the next cycle boundary to process (boundary k is at k × cycle).
    next_boundary: u64,
    queue: VecDeque<Queued>,
    /// When the last target arrived (slave entry at first).
    last_arrival: Duration,
    /// 0x102: arrival time of the last consumed target.
    last_consumed_arrival: Option<Duration>,
}

/// The layout of slvMove replies for a receive format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct RecvLayout {
    kind: i32,
    timestamp: bool,
    hand_io: bool,
    current: bool,
    mini_io: bool,
}

impl RecvLayout {
    fn parse(format: i32) -> Option<RecvLayout> {
        let kind = format & 0xF;
        if !(1..=5).contains(&kind) || format & !(0xF | RECV_FORMAT_EXTRAS) != 0 {
            return None;
        }
        Some(RecvLayout {
            kind,
            timestamp: format & 0x10 != 0,
            hand_io: format & 0x20 != 0,
            current: format & 0x40 != 0,
            mini_io: format & 0x100 != 0,
        })
    }

    fn bare(self) -> bool {
        !(self.timestamp || self.hand_io || self.current || self.mini_io)
    }
}

#[derive(Debug)]
struct Robot {
    joints_deg: [f64; J_POSE_LEN],
    motor_on: bool,
    arm: Option<ConnId>,
    slave: Option<Slave>,
    /// A slave-mode error found between requests, reported by the next slvMove.
    fault: Option<Hresult>,
    /// The latched controller error (`@ERROR_CODE`).
    error_code: Option<Hresult>,
    recv_format: i32,
    /// slvRecvFormat's timestamp unit: false = ms, true = µs.
    recv_micros: bool,
    send_format: i32,
}

/// Objects one connection (TCP) or peer (UDP) has opened.
#[derive(Debug, Default)]
struct Conn {
    controller_open: bool,
    robot_open: bool,
    variables: Vec<i32>,
    wdt: Option<Duration>,
}

#[derive(Debug, Default)]
struct Counters {
    executed: u64,
    received: u64,
    consumed: u64,
    dropped: u64,
    buffer_full: u64,
    cycles: u64,
    starved: u64,
    slave_errors: u64,
}

/// Flange forward kinematics and a small inverse for P/T poses.
struct Kinematics {
    state: KinematicState,
    flange: FrameId,
}

impl std::fmt::Debug for Kinematics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Kinematics(VS050 flange)")
    }
}

impl Kinematics {
    /// The VS050 model, if the arm has its six joints.
    fn vs050(dof: usize) -> Option<Kinematics> {
        if dof != 6 {
            return None;
        }
        let model = Model::from_urdf_str(VS050_URDF).ok()?;
        let flange = model.frame_id("flange").ok()?;
        (model.nq == 6).then(|| Kinematics {
            state: KinematicState::new(Arc::new(model)),
            flange,
        })
    }

    /// Flange pose in the base frame for joints \[deg\].
    fn pose(&mut self, joints_deg: &[f64; J_POSE_LEN]) -> Option<Isometry3<f64>> {
        let q: [f64; 6] = std::array::from_fn(|i| joints_deg[i].to_radians());
        self.state.update(&q).ok()?;
        self.state.frame_pose(self.flange).ok().copied()
    }

    /// Joints \[deg\] reaching `target` from `start` (Newton steps on the
    /// flange pose with a finite-difference Jacobian); `None` if they do
    /// not converge to 1e-9 m / 1e-9 rad in 30 steps.
    fn inverse(
        &mut self,
        target: &Isometry3<f64>,
        start: &[f64; J_POSE_LEN],
    ) -> Option<[f64; J_POSE_LEN]> {
        let mut q = *start;
        for _ in 0..30 {
            let e = pose_error(target, &self.pose(&q)?);
            if e.norm() < 1e-9 {
                return Some(q);
            }
            let mut jac = Matrix6::zeros();
            let h = 1e-6; // [deg]
            for j in 0..6 {
                let mut qh = q;
                qh[j] += h;
                let eh = pose_error(target, &self.pose(&qh)?);
                jac.set_column(j, &((e - eh) / h));
            }
            let dq = jac.lu().solve(&e)?;
            if !dq.iter().all(|v| v.is_finite()) {
                return None;
            }
            for j in 0..6 {
                q[j] += dq[j];
            }
        }
        None
    }
}

/// Position error \[m\] and rotation vector \[rad\] from `at` to `target`.
fn pose_error(target: &Isometry3<f64>, at: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - at.translation.vector;
    let dr = (target.rotation * at.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// The simulated controller's state machine. See the module docs.
#[derive(Debug)]
pub struct Controller {
    settings: SimSettings,
    lower_deg: Vec<f64>,
    upper_deg: Vec<f64>,
    /// Per-cycle step bound \[deg\].
    max_step_deg: Vec<f64>,
    kinematics: Option<Kinematics>,
    robot: Robot,
    conns: HashMap<ConnId, Conn>,
    counters: Counters,
}

/// What a handler produced: the code and, for value-returning functions, the value.
type Outcome = Result<Option<Variant>, Hresult>;

impl Controller {
    /// A controller at rest: motor off, no slave mode, joints at
    /// `settings.initial_joints`.
    pub fn new(settings: SimSettings) -> Result<Controller, SimError> {
        settings.validate()?;
        let limits = &settings.limits;
        let cycle = settings.cycle.as_secs_f64();
        let mut joints_deg = [0.0; J_POSE_LEN];
        for (d, q) in joints_deg.iter_mut().zip(&settings.initial_joints) {
            *d = q.to_degrees();
        }
        Ok(Controller {
            lower_deg: limits.lower.iter().map(|q| q.to_degrees()).collect(),
            upper_deg: limits.upper.iter().map(|q| q.to_degrees()).collect(),
            max_step_deg: limits
                .velocity
                .iter()
                .map(|v| (v * cycle).to_degrees())
                .collect(),
            kinematics: Kinematics::vs050(limits.dof()),
            robot: Robot {
                joints_deg,
                motor_on: false,
                arm: None,
                slave: None,
                fault: None,
                error_code: None,
                recv_format: settings.initial_recv_format,
                recv_micros: false,
                send_format: 0,
            },
            conns: HashMap::new(),
            counters: Counters::default(),
            settings,
        })
    }

    /// The settings in force.
    pub fn settings(&self) -> &SimSettings {
        &self.settings
    }

    /// Registers a new connection (TCP) or peer (UDP).
    pub fn connect(&mut self, conn: ConnId) {
        self.conns.insert(conn, Conn::default());
    }

    /// A connection ended: its slave mode and arm are released, as Denso's
    /// server releases the objects of a closed connection.
    pub fn disconnect(&mut self, conn: ConnId, now: Duration) {
        self.advance(now);
        self.conns.remove(&conn);
        self.release_owner(conn);
    }

    /// Connections registered and not yet disconnected.
    pub fn connections(&self) -> usize {
        self.conns.len()
    }

    /// A snapshot at controller time `now` \[s\] (processes the cycles up to
    /// `now` first). Transport figures are zero here.
    pub fn status(&mut self, now: Duration) -> SimStatus {
        self.advance(now);
        let dof = self.settings.limits.dof();
        let r = &self.robot;
        let c = &self.counters;
        SimStatus {
            joints: r.joints_deg[..dof].iter().map(|d| d.to_radians()).collect(),
            motor_on: r.motor_on,
            arm_taken: r.arm.is_some(),
            slave_mode: r.slave.as_ref().map(|s| s.word),
            error_code: r.error_code,
            recv_format: r.recv_format,
            requests_executed: c.executed,
            targets_received: c.received,
            targets_consumed: c.consumed,
            targets_dropped: c.dropped,
            buffer_full: c.buffer_full,
            cycles: c.cycles,
            starved_cycles: c.starved,
            slave_errors: c.slave_errors,
            tcp_connections: 0,
            tcp_connections_closed: 0,
            malformed_frames: 0,
            timed_out_connections: 0,
        }
    }

    /// Executes one request from `conn` at controller time `now` \[s\].
    /// An unknown `conn` is registered first.
    pub fn handle(&mut self, conn: ConnId, req: &Request, now: Duration) -> Response {
        self.advance(now);
        self.counters.executed += 1;
        self.conns.entry(conn).or_default();
        let mut release_at = now;
        let returns_value = matches!(
            req.func,
            FuncId::ControllerConnect
                | FuncId::ControllerGetRobot
                | FuncId::ControllerGetVariable
                | FuncId::ControllerExecute
                | FuncId::RobotGetVariable
                | FuncId::RobotExecute
                | FuncId::VariableGetValue
        );
        let args = &req.args;
        let outcome: Outcome = match req.func {
            FuncId::ServiceStart => self.service_start(conn, args).map(|()| None),
            FuncId::ServiceStop => {
                self.close_all(conn);
                Ok(None)
            }
            FuncId::ControllerConnect => self.controller_connect(conn, args).map(Some),
            FuncId::ControllerDisconnect => self.controller_disconnect(conn, args).map(|()| None),
            FuncId::ControllerGetRobot => self.controller_get_robot(conn, args).map(Some),
            FuncId::ControllerGetVariable => self.get_variable(conn, args, true).map(Some),
            FuncId::RobotGetVariable => self.get_variable(conn, args, false).map(Some),
            FuncId::ControllerExecute => self.controller_execute(conn, args).map(Some),
            FuncId::RobotExecute => self
                .robot_execute(conn, args, now, &mut release_at)
                .map(Some),
            FuncId::RobotRelease => self.robot_release(conn, args).map(|()| None),
            FuncId::VariableGetValue => self.variable_get(conn, args).map(Some),
            FuncId::VariablePutValue => self
                .variable_put(conn, args, now, &mut release_at)
                .map(|()| None),
            FuncId::VariableRelease => self.variable_release(conn, args).map(|()| None),
            _ => Err(Hresult::E_NOTIMPL),
        };
        let (hresult, value) = match outcome {
            Ok(v) => (Hresult::S_OK, v),
            Err(hr) => (hr, None),
        };
        // Denso's server answers E_NOTIMPL with argc 0 and otherwise uses
        // the function's fixed flag, even on failure.
        let args = match (returns_value && hresult != Hresult::E_NOTIMPL, value) {
            (true, v) => vec![v.unwrap_or(Variant::Empty)],
            (false, _) => Vec::new(),
        };
        let heartbeat = self.conns.get(&conn).and_then(|c| c.wdt);
        Response {
            reply: Reply {
                serial: req.serial,
                reserved: 0,
                hresult,
                args,
            },
            release_at,
            heartbeat,
        }
    }

    // ---------------------------------------------------------- time

    /// Processes every cycle boundary up to `now`.
    pub fn advance(&mut self, now: Duration) {
        let cycle = self.settings.cycle.as_nanos().max(1);
        let last = (now.as_nanos() / cycle) as u64;
        let deadline = self.settings.late_command_deadline;
        loop {
            let Some(slave) = self.robot.slave.as_mut() else {
                return;
            };
            if slave.next_boundary > last {
                return;
            }
            if slave.queue.is_empty() {
                // Starved cycles in bulk: up to the late-command boundary.
                let late_after = slave.last_arrival + deadline;
                let late_at = (late_after.as_nanos() / cycle) as u64 + 1;
                let late_at = late_at.max(slave.next_boundary);
                if late_at <= last {
                    let n = late_at - slave.next_boundary + 1;
                    self.counters.cycles += n;
                    self.counters.starved += n;
                    self.fail_slave(Hresult::E_SLAVE_COMMAND_LATE);
                    return;
                }
                let n = last - slave.next_boundary + 1;
                self.counters.cycles += n;
                self.counters.starved += n;
                slave.next_boundary = last + 1;
                return;
            }
            let b = slave.next_boundary;
            slave.next_boundary += 1;
            self.counters.cycles += 1;
            self.consume_at(b);
        }
    }

    /// Boundary `b` with a non-empty queue.
    fn consume_at(&mut self, b: u64) {
        let Some(slave) = self.robot.slave.as_mut() else {
            return;
        };
        let taken = match slave.kind {
            Kind::SyncWait if slave.queue.front().is_some_and(|q| q.boundary != b) => None,
            _ => slave.queue.pop_front(),
        };
        let Some(target) = taken else {
            self.counters.starved += 1;
            return;
        };
        let cycles = match slave.kind {
            // The caller's clock is not the controller's: allow the step the
            // caller's own arrival gap implies, clamped to 1..=2 cycles.
            Kind::Async => {
                let cycle = self.settings.cycle.as_secs_f64();
                let gap = slave.last_consumed_arrival.map_or(cycle, |prev| {
                    target.arrived.saturating_sub(prev).as_secs_f64()
                });
                slave.last_consumed_arrival = Some(target.arrived);
                (gap / cycle).clamp(1.0, 2.0)
            }
            Kind::Buffered => 1.0,
            Kind::SyncWait => f64::INFINITY, // checked when it arrived
        };
        if let Err(hr) = self.check_step(&self.robot.joints_deg, &target.joints_deg, cycles) {
            self.fail_slave(hr);
            return;
        }
        self.robot.joints_deg = target.joints_deg;
        self.counters.consumed += 1;
    }

    /// A slave-mode error: leave slave mode, latch the error, motor off
    /// ("returns to 0 on error"; the ROS driver's recovery then runs
    /// ClearError, motor on and slvChangeMode, so the motor is modelled as
    /// off [?]). The next slvMove reports `hr`.
    fn fail_slave(&mut self, hr: Hresult) {
        self.robot.slave = None;
        self.robot.fault = Some(hr);
        self.robot.error_code = Some(hr);
        self.robot.motor_on = false;
        self.counters.slave_errors += 1;
    }

    // ---------------------------------------------------------- objects

    /// True when a connection other than `conn` holds the arm (TakeArm).
    fn held_by_other(&self, conn: ConnId) -> bool {
        self.robot.arm.is_some_and(|owner| owner != conn)
    }

    fn release_owner(&mut self, conn: ConnId) {
        if self.robot.arm == Some(conn) {
            self.robot.arm = None;
            self.robot.slave = None;
        }
    }

    fn conn(&mut self, conn: ConnId) -> &mut Conn {
        self.conns.entry(conn).or_default()
    }

    /// `E_HANDLE` unless argument `index` is this connection's open
    /// controller handle (`controller`) or robot handle.
    fn check_handle(
        &mut self,
        conn: ConnId,
        args: &[Variant],
        index: usize,
        controller: bool,
    ) -> Result<(), Hresult> {
        let handle = i4(args, index)?;
        let c = self.conn(conn);
        let open = if controller {
            handle == CONTROLLER_HANDLE && c.controller_open
        } else {
            handle == ROBOT_HANDLE && c.robot_open
        };
        if open { Ok(()) } else { Err(Hresult::E_HANDLE) }
    }

    fn close_all(&mut self, conn: ConnId) {
        let c = self.conn(conn);
        c.robot_open = false;
        c.controller_open = false;
        c.variables.clear();
        self.release_owner(conn);
    }

    /// Parses `WDT=<ms>` from a comma-separated option list (keys ignore case/spaces).
    fn service_start(&mut self, conn: ConnId, args: &[Variant]) -> Result<(), Hresult> {
        let option = if args.is_empty() { "" } else { bstr(args, 0)? };
        let mut wdt = None;
        for item in option.split(',') {
            let Some((key, value)) = item.split_once('=') else {
                continue;
            };
            let key = key.trim();
            if key.eq_ignore_ascii_case("WDT") || key.eq_ignore_ascii_case("InvokeTimeout") {
                let ms: u64 = value.trim().parse().map_err(|_| Hresult::E_INVALIDARG)?;
                let d = Duration::from_millis(ms);
                if d < MIN_WDT {
                    return Err(Hresult::E_INVALIDARG);
                }
                if key.eq_ignore_ascii_case("WDT") {
                    wdt = Some(d);
                }
            }
        }
        self.conn(conn).wdt = wdt;
        Ok(())
    }

    fn controller_connect(&mut self, conn: ConnId, args: &[Variant]) -> Result<Variant, Hresult> {
        expect_argc(args, 4)?;
        for i in [0, 2, 3] {
            bstr(args, i)?;
        }
        let provider = bstr(args, 1)?;
        if !self
            .settings
            .providers
            .iter()
            .any(|p| p.eq_ignore_ascii_case(provider))
        {
            return Err(Hresult::E_INVALIDARG);
        }
        self.conn(conn).controller_open = true;
        Ok(Variant::I4(CONTROLLER_HANDLE))
    }

    fn controller_disconnect(&mut self, conn: ConnId, args: &[Variant]) -> Result<(), Hresult> {
        expect_argc(args, 1)?;
        self.check_handle(conn, args, 0, true)?;
        self.close_all(conn);
        Ok(())
    }

    fn controller_get_robot(&mut self, conn: ConnId, args: &[Variant]) -> Result<Variant, Hresult> {
        expect_argc(args, 3)?;
        self.check_handle(conn, args, 0, true)?;
        let name = bstr(args, 1)?;
        bstr(args, 2)?;
        if !(name.is_empty() || name.eq_ignore_ascii_case("Arm")) {
            return Err(Hresult::E_INVALIDARG);
        }
        self.conn(conn).robot_open = true;
        Ok(Variant::I4(ROBOT_HANDLE))
    }

    fn robot_release(&mut self, conn: ConnId, args: &[Variant]) -> Result<(), Hresult> {
        expect_argc(args, 1)?;
        self.check_handle(conn, args, 0, false)?;
        self.conn(conn).robot_open = false;
        self.release_owner(conn);
        Ok(())
    }

    /// Controller_GetVariable (`@ERROR_CODE`) or Robot_GetVariable
    /// (`@CURRENT_ANGLE`, `@SERVO_ON`); names ignore case.
    fn get_variable(
        &mut self,
        conn: ConnId,
        args: &[Variant],
        on_controller: bool,
    ) -> Result<Variant, Hresult> {
        expect_argc(args, 3)?;
        let name = bstr(args, 1)?;
        bstr(args, 2)?;
        self.check_handle(conn, args, 0, on_controller)?;
        let known: &[(&str, i32)] = if on_controller {
            &[("@ERROR_CODE", ERROR_CODE_VARIABLE)]
        } else {
            &[
                ("@CURRENT_ANGLE", CURRENT_ANGLE_VARIABLE),
                ("@SERVO_ON", SERVO_ON_VARIABLE),
            ]
        };
        let (_, id) = known
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .ok_or(Hresult::E_INVALIDARG)?;
        let c = self.conn(conn);
        if !c.variables.contains(id) {
            c.variables.push(*id);
        }
        Ok(Variant::I4(*id))
    }

    fn open_variable(&mut self, conn: ConnId, args: &[Variant], n: usize) -> Result<i32, Hresult> {
        expect_argc(args, n)?;
        let id = i4(args, 0)?;
        if !self.conn(conn).variables.contains(&id) {
            return Err(Hresult::E_HANDLE);
        }
        Ok(id)
    }

    fn variable_get(&mut self, conn: ConnId, args: &[Variant]) -> Result<Variant, Hresult> {
        Ok(match self.open_variable(conn, args, 1)? {
            ERROR_CODE_VARIABLE => Variant::I4(self.robot.error_code.map_or(0, |h| h.0)),
            CURRENT_ANGLE_VARIABLE => Variant::R8Array(self.robot.joints_deg.to_vec()),
            _ => Variant::Bool(self.robot.motor_on),
        })
    }

    fn variable_put(
        &mut self,
        conn: ConnId,
        args: &[Variant],
        now: Duration,
        release_at: &mut Duration,
    ) -> Result<(), Hresult> {
        if self.open_variable(conn, args, 2)? != SERVO_ON_VARIABLE {
            return Err(Hresult::E_ACCESSDENIED); // read-only
        }
        // `@SERVO_ON` is the motor: the arm's owner's, as `Motor` is.
        if self.held_by_other(conn) {
            return Err(Hresult::E_ACCESSDENIED);
        }
        match args[1] {
            Variant::Bool(on) => self.set_motor(on, now, release_at),
            _ => Err(Hresult::E_INVALIDARG),
        }
    }

    fn variable_release(&mut self, conn: ConnId, args: &[Variant]) -> Result<(), Hresult> {
        let id = self.open_variable(conn, args, 1)?;
        self.conn(conn).variables.retain(|v| *v != id);
        Ok(())
    }

    /// Controller_Execute: `ClearError`, `GetCurErrorInfo`,
    /// `GetErrorDescription`. All refused with `E_ACCESSDENIED` in slave
    /// mode (the ROS driver marks them "do not call in b-CAP slave"; the
    /// code is this simulator's choice) and from a connection that does not
    /// hold the arm while another does.
    fn controller_execute(&mut self, conn: ConnId, args: &[Variant]) -> Result<Variant, Hresult> {
        expect_argc(args, 3)?;
        self.check_handle(conn, args, 0, true)?;
        let command = bstr(args, 1)?;
        // In slave mode (the ROS driver: "do not call in b-CAP slave"), and
        // from a connection other than the arm's owner: ClearError would
        // clear the owner's latched error.
        if self.robot.slave.is_some() || self.held_by_other(conn) {
            return Err(Hresult::E_ACCESSDENIED);
        }
        match command {
            "ClearError" => {
                self.robot.error_code = None;
                self.robot.fault = None;
                Ok(Variant::Empty)
            }
            // [?] The real reply layout is not in the notes: here a VARIANT
            // array [I4 code, BSTR description] (code 0 and "" when none).
            "GetCurErrorInfo" => {
                let code = self.robot.error_code;
                Ok(Variant::VariantArray(vec![
                    Variant::I4(code.map_or(0, |h| h.0)),
                    Variant::Bstr(code.map_or(String::new(), describe)),
                ]))
            }
            "GetErrorDescription" => {
                let code = args[2].as_i4().ok_or(Hresult::E_INVALIDARG)?;
                Ok(Variant::Bstr(describe(Hresult(code))))
            }
            _ => Err(Hresult::E_INVALIDARG),
        }
    }

    fn robot_execute(
        &mut self,
        conn: ConnId,
        args: &[Variant],
        now: Duration,
        release_at: &mut Duration,
    ) -> Result<Variant, Hresult> {
        expect_argc(args, 3)?;
        self.check_handle(conn, args, 0, false)?;
        let command = bstr(args, 1)?;
        let param = &args[2];
        let empty = Ok(Variant::Empty);
        // One owner per arm (TakeArm): while another connection holds it,
        // every command that would change the arm or its slave session is
        // refused before it is looked at, and changes nothing. Reading the
        // joints and the pose stays open to everyone.
        if self.held_by_other(conn) && !matches!(command, "CurJnt" | "HighCurJntEx" | "CurPos") {
            return Err(Hresult::E_ACCESSDENIED);
        }
        match command {
            "slvMove" => self.slv_move(conn, param, now, release_at),
            "slvChangeMode" => self.change_mode(conn, param, now).and(empty),
            "TakeArm" => self.take_arm(conn, param).and(empty),
            "GiveArm" => {
                self.release_owner(conn);
                empty
            }
            "Motor" => {
                let state = match param {
                    Variant::I4(s) => *s,
                    Variant::I4Array(a) if !a.is_empty() && a.len() <= 2 => a[0],
                    _ => return Err(Hresult::E_INVALIDARG),
                };
                self.set_motor(state != 0, now, release_at).and(empty)
            }
            "CurJnt" => Ok(Variant::R8Array(self.robot.joints_deg.to_vec())),
            "HighCurJntEx" => {
                let mut values = Vec::with_capacity(J_POSE_LEN + 1);
                values.push(now.as_secs_f64() * 1000.0);
                values.extend_from_slice(&self.robot.joints_deg);
                Ok(Variant::R8Array(values))
            }
            "CurPos" => {
                let joints = self.robot.joints_deg;
                let kin = self.kinematics.as_mut().ok_or(Hresult::E_NOTIMPL)?;
                let pose = kin.pose(&joints).ok_or(Hresult::E_FAIL)?;
                Ok(Variant::R8Array(pose::to_p(&pose, 0).to_vec()))
            }
            "slvSendFormat" => {
                let f = param.as_i4().ok_or(Hresult::E_INVALIDARG)?;
                if f & !SEND_FORMAT_BITS != 0 {
                    return Err(Hresult::E_INVALIDARG);
                }
                self.robot.send_format = f;
                empty
            }
            "slvRecvFormat" => {
                let (f, unit) = match param {
                    Variant::I4(f) => (*f, 0),
                    Variant::I4Array(a) if a.len() == 1 => (a[0], 0),
                    Variant::I4Array(a) if a.len() == 2 => (a[0], a[1]),
                    _ => return Err(Hresult::E_INVALIDARG),
                };
                let layout = RecvLayout::parse(f).ok_or(Hresult::E_INVALIDARG)?;
                if !(0..=1).contains(&unit) || (layout.kind != 2 && self.kinematics.is_none()) {
                    return Err(Hresult::E_INVALIDARG);
                }
                self.robot.recv_format = f;
                self.robot.recv_micros = unit == 1;
                empty
            }
            _ => Err(Hresult::E_INVALIDARG),
        }
    }

    fn take_arm(&mut self, conn: ConnId, param: &Variant) -> Result<(), Hresult> {
        let valid = match param {
            Variant::Empty => true,
            Variant::I4Array(a) => matches!(a.as_slice(), [0] | [0, _]),
            _ => false,
        };
        if !valid {
            return Err(Hresult::E_INVALIDARG);
        }
        match self.robot.arm {
            Some(other) if other != conn => Err(Hresult::E_ACCESSDENIED),
            _ => {
                self.robot.arm = Some(conn);
                Ok(())
            }
        }
    }

    /// Motor on is refused while an error is latched (ClearError first).
    fn set_motor(
        &mut self,
        on: bool,
        now: Duration,
        release_at: &mut Duration,
    ) -> Result<(), Hresult> {
        if !on {
            self.robot.motor_on = false;
            self.robot.slave = None;
            return Ok(());
        }
        if let Some(code) = self.robot.error_code {
            return Err(code);
        }
        self.robot.motor_on = true;
        *release_at = now + self.settings.motor_on_delay;
        Ok(())
    }

    fn change_mode(&mut self, conn: ConnId, param: &Variant, now: Duration) -> Result<(), Hresult> {
        let word = param.as_i4().ok_or(Hresult::E_INVALIDARG)?;
        if word == 0 {
            self.robot.slave = None;
            self.robot.fault = None;
            return Ok(());
        }
        let pose = match word & 0xF {
            1 => PoseKind::P,
            2 => PoseKind::J,
            3 => PoseKind::T,
            _ => return Err(Hresult::E_INVALIDARG),
        };
        let kind = match word & !0xF {
            0x000 => Kind::Buffered,
            0x100 => Kind::Async,
            0x200 => Kind::SyncWait,
            _ => return Err(Hresult::E_INVALIDARG),
        };
        if pose != PoseKind::J && self.kinematics.is_none() {
            return Err(Hresult::E_INVALIDARG);
        }
        if let Some(code) = self.robot.error_code {
            return Err(code);
        }
        if self.robot.arm != Some(conn) {
            return Err(Hresult::E_ACCESSDENIED);
        }
        if !self.robot.motor_on {
            return Err(Hresult::E_MOTOR_OFF);
        }
        let cycle = self.settings.cycle.as_nanos().max(1);
        self.robot.fault = None;
        self.robot.slave = Some(Slave {
            word,
            kind,
            pose,
            next_boundary: (now.as_nanos() / cycle) as u64 + 1,
            queue: VecDeque::with_capacity(self.settings.buffer_len),
            last_arrival: now,
            last_consumed_arrival: None,
        });
        Ok(())
    }

    /// `slvMove`: validate, then queue (mode 0), overwrite (0x102) or
    /// reserve the next free cycle (0x202).
    fn slv_move(
        &mut self,
        conn: ConnId,
        param: &Variant,
        now: Duration,
        release_at: &mut Duration,
    ) -> Result<Variant, Hresult> {
        let result = self.slv_move_inner(conn, param, now, release_at);
        match result {
            Err(hr) if hr == Hresult::E_BUF_FULL => self.counters.buffer_full += 1,
            Err(hr) if self.robot.slave.is_some() => {
                // "returns to 0 on error". Controller errors (0x84xxxxxx:
                // late command, step too large) are latched; a bad argument
                // only ends slave mode. (A caller that does not hold the arm
                // never gets here: robot_execute refuses it first.)
                self.robot.slave = None;
                self.counters.slave_errors += 1;
                if hr.code() & 0xFF00_0000 == 0x8400_0000 {
                    self.robot.error_code = Some(hr);
                    self.robot.motor_on = false;
                }
            }
            _ => {}
        }
        result
    }

    fn slv_move_inner(
        &mut self,
        conn: ConnId,
        param: &Variant,
        now: Duration,
        release_at: &mut Duration,
    ) -> Result<Variant, Hresult> {
        let Some(pose) = self.robot.slave.as_ref().map(|s| s.pose) else {
            return Err(self
                .robot
                .fault
                .take()
                .unwrap_or(Hresult::E_NOT_IN_SLAVE_MODE));
        };
        if self.robot.arm != Some(conn) {
            return Err(Hresult::E_ACCESSDENIED);
        }
        let target = self.parse_pose(pose, param)?;
        let cycle = self.settings.cycle;
        let buffer_len = self.settings.buffer_len;
        let current = self.robot.joints_deg;
        let Some(slave) = self.robot.slave.as_mut() else {
            return Err(Hresult::E_NOT_IN_SLAVE_MODE);
        };
        let mut queued = Queued {
            joints_deg: target,
            arrived: now,
            boundary: 0,
        };
        match slave.kind {
            Kind::Async => {
                if slave.queue.pop_back().is_some() {
                    self.counters.dropped += 1;
                }
                slave.queue.push_back(queued);
            }
            Kind::Buffered => {
                if slave.queue.len() >= buffer_len {
                    return Err(Hresult::E_BUF_FULL);
                }
                slave.queue.push_back(queued);
            }
            Kind::SyncWait => {
                let (from, after) = match slave.queue.back() {
                    Some(q) => (q.joints_deg, q.boundary + 1),
                    None => (current, slave.next_boundary),
                };
                queued.boundary = after.max(slave.next_boundary);
                let boundary = queued.boundary;
                self.check_step(&from, &target, 1.0)?;
                let Some(slave) = self.robot.slave.as_mut() else {
                    return Err(Hresult::E_NOT_IN_SLAVE_MODE);
                };
                slave.queue.push_back(queued);
                slave.last_arrival = now;
                self.counters.received += 1;
                *release_at = cycle
                    .checked_mul(u32::try_from(boundary).unwrap_or(u32::MAX))
                    .unwrap_or(now);
                return self.slave_reply(&target, *release_at);
            }
        }
        slave.last_arrival = now;
        self.counters.received += 1;
        let current = self.robot.joints_deg;
        self.slave_reply(&current, now)
    }

    /// The slvMove argument as joints \[deg\]: a J pose (8 values), or a P
    /// (7) / T (10) pose solved to joints from the current ones; inside the
    /// limits. With send-format bits, a VARIANT array `[pose, MiniIO?, HandIO?]`.
    fn parse_pose(
        &mut self,
        kind: PoseKind,
        param: &Variant,
    ) -> Result<[f64; J_POSE_LEN], Hresult> {
        let pose = if self.robot.send_format == 0 {
            param
        } else {
            let extras = [0x100, 0x020]
                .iter()
                .filter(|b| self.robot.send_format & **b != 0)
                .count();
            match param {
                Variant::VariantArray(items) if items.len() == 1 + extras => &items[0],
                _ => return Err(Hresult::E_INVALIDARG),
            }
        };
        let values = pose.as_r8_slice().ok_or(Hresult::E_INVALIDARG)?;
        if values.len() != kind.len() || !values.iter().all(|v| v.is_finite()) {
            return Err(Hresult::E_INVALIDARG);
        }
        let mut joints = [0.0; J_POSE_LEN];
        match kind {
            PoseKind::J => joints.copy_from_slice(values),
            PoseKind::P | PoseKind::T => {
                let target = if kind == PoseKind::P {
                    pose::from_p(values)
                } else {
                    pose::from_t(values)
                }
                .ok_or(Hresult::E_INVALIDARG)?;
                let start = self.robot.joints_deg;
                let kin = self.kinematics.as_mut().ok_or(Hresult::E_INVALIDARG)?;
                joints = kin.inverse(&target, &start).ok_or(Hresult::E_INVALIDARG)?;
            }
        }
        let inside = joints
            .iter()
            .zip(self.lower_deg.iter().zip(&self.upper_deg))
            .all(|(q, (lo, hi))| q >= lo && q <= hi);
        if !inside {
            return Err(Hresult::E_INVALIDARG);
        }
        Ok(joints)
    }

    /// The slvMove reply for joints \[deg\] in the receive format in force.
    fn slave_reply(
        &mut self,
        joints: &[f64; J_POSE_LEN],
        at: Duration,
    ) -> Result<Variant, Hresult> {
        let layout = RecvLayout::parse(self.robot.recv_format).ok_or(Hresult::E_FAIL)?;
        let mut pose = Vec::with_capacity(18);
        if layout.kind != 2 {
            let kin = self.kinematics.as_mut().ok_or(Hresult::E_FAIL)?;
            let flange = kin.pose(joints).ok_or(Hresult::E_FAIL)?;
            match layout.kind {
                1 | 4 => pose.extend_from_slice(&pose::to_p(&flange, 0)),
                _ => pose.extend_from_slice(&pose::to_t(&flange, 0)),
            }
        }
        if matches!(layout.kind, 2 | 4 | 5) {
            pose.extend_from_slice(joints);
        }
        if layout.bare() {
            return Ok(Variant::R8Array(pose));
        }
        let mut items = Vec::with_capacity(6);
        if layout.timestamp {
            let t = if self.robot.recv_micros {
                at.as_micros()
            } else {
                at.as_millis()
            };
            // The controller's timer wraps like a 32-bit counter.
            items.push(Variant::I4(t as u32 as i32));
        }
        items.push(Variant::R8Array(pose));
        if layout.mini_io {
            items.push(Variant::I4(0));
        }
        if layout.hand_io {
            items.push(Variant::I4(0));
        }
        if layout.current {
            items.push(Variant::R8Array(vec![0.0; J_POSE_LEN]));
        }
        Ok(Variant::VariantArray(items))
    }

    /// Every joint may move at most `velocity × cycle × cycles` per consumed target.
    fn check_step(
        &self,
        from: &[f64; J_POSE_LEN],
        to: &[f64; J_POSE_LEN],
        cycles: f64,
    ) -> Result<(), Hresult> {
        let tolerance = self.settings.step_tolerance_deg;
        for (joint, max) in self.max_step_deg.iter().enumerate() {
            if (to[joint] - from[joint]).abs() > max * cycles + tolerance {
                return Err(Hresult::joint_velocity_too_large(joint as u8 + 1));
            }
        }
        Ok(())
    }
}

/// A text for an error code (GetErrorDescription, GetCurErrorInfo).
fn describe(code: Hresult) -> String {
    code.name()
        .map_or_else(|| format!("error 0x{:08X}", code.code()), str::to_owned)
}

fn bstr(args: &[Variant], i: usize) -> Result<&str, Hresult> {
    args.get(i)
        .and_then(Variant::as_str)
        .ok_or(Hresult::E_INVALIDARG)
}

fn i4(args: &[Variant], i: usize) -> Result<i32, Hresult> {
    args.get(i)
        .and_then(Variant::as_i4)
        .ok_or(Hresult::E_INVALIDARG)
}

fn expect_argc(args: &[Variant], n: usize) -> Result<(), Hresult> {
    if args.len() == n {
        Ok(())
    } else {
        Err(Hresult::E_INVALIDARG)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_settings_match_their_docs() {
        let s = SimSettings::default();
        assert_eq!(s.cycle, Duration::from_millis(8));
        assert_eq!(s.late_command_deadline, Duration::from_millis(200));
        assert_eq!(s.buffer_len, 3);
        assert_eq!(s.initial_joints, vec![0.0; 6]);
        assert_eq!(s.motor_on_delay, Duration::ZERO);
        assert_eq!(s.step_tolerance_deg, 1e-6);
        assert_eq!(s.initial_recv_format, 0x0002);
        assert_eq!(s.providers, vec!["CaoProv.DENSO.VRC".to_owned()]);
        assert_eq!(s.max_tcp_clients, 20);
        assert_eq!(s.frame_timeout, Duration::from_secs(1));
        assert_eq!(s.idle_timeout, Duration::from_secs(60));
        assert!(s.validate().is_ok());
    }

    #[test]
    fn p_and_t_poses_round_trip_through_the_inverse() {
        let mut kin = Kinematics::vs050(6).unwrap();
        let q = [10.0, 20.0, 70.0, 5.0, 30.0, -40.0, 0.0, 0.0];
        let pose = kin.pose(&q).unwrap();
        let p = pose::to_p(&pose, 0);
        let back = pose::from_p(&p).unwrap();
        assert!(pose_error(&pose, &back).norm() < 1e-12);
        let t = pose::to_t(&pose, 0);
        assert!(pose_error(&pose, &pose::from_t(&t).unwrap()).norm() < 1e-12);
        let start = [11.0, 19.0, 71.0, 4.0, 31.0, -41.0, 0.0, 0.0];
        let solved = kin.inverse(&back, &start).unwrap();
        for j in 0..6 {
            assert!((solved[j] - q[j]).abs() < 1e-6, "{solved:?}");
        }
    }
}

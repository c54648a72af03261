//! A simulated RC8 controller with a VS050 arm, serving b-CAP on TCP and UDP.
//!
//! [`SimController::start`] binds a TCP listener and a UDP socket on the
//! caller's address (`127.0.0.1:0` in tests; the UDP socket takes the TCP
//! port when it is free) and serves them from two std threads. Both
//! transports drive one shared robot, as the ROS driver's two connections
//! do. TCP clients are served one at a time, in turn; UDP peers are told
//! apart by address. [`SimController::shutdown`] (or dropping the handle)
//! stops and joins both threads.
//!
//! What is modelled (protocol reference, sections 4-8):
//! - Service_Start/Stop (with the `WDT` heartbeat option), Controller_Connect
//!   (provider `CaoProv.DENSO.VRC` or `CaoProv.DENSO.RC8`, any case),
//!   Controller_Disconnect, Controller_GetRobot (name `""` or `"Arm"`),
//!   Robot_Release; Robot_Execute commands `TakeArm`, `GiveArm`, `Motor`,
//!   `CurJnt`, `HighCurJntEx`, `slvSendFormat` (0 only), `slvRecvFormat`
//!   (0x0002 only), `slvChangeMode` (0, 0x202, 0x102) and `slvMove`.
//!   Other known functions get `E_NOTIMPL`, unknown ids `E_INVALIDARG`,
//!   both with argc 0; Robot_Execute, Connect and GetRobot always answer
//!   with argc 1 (`VT_EMPTY` on failure), like Denso's server library.
//! - Handles are small positive numbers: controller 1, robot 2.
//! - Slave mode needs the arm (TakeArm) and the motor on. slvMove takes a
//!   `VT_R8` array of exactly 8 values \[deg\]; J1..J6 must be inside the
//!   limits. In 0x202 the reply waits for the next controller cycle; in
//!   0x102 the target is buffered (newest wins) and consumed at the next
//!   cycle. Each consumed target may move a joint by at most
//!   `velocity × cycle` (0x102: `velocity × gap`, where gap is the time
//!   between the arrivals of the two consumed targets, clamped to 1..=2
//!   cycles, so the caller's clock jitter does not trip it); the measured
//!   pose then equals the target (ideal tracking). In 0x102 the reply
//!   carries the pose before the new target is consumed. Once more than
//!   [`SimSettings::late_command_deadline`] has passed since the last
//!   slvMove, the robot leaves slave mode with the late-command code,
//!   which the next slvMove reports (checked lazily, at each request and
//!   in [`SimController::status`]; no timer thread). Every slave-mode error
//!   also leaves slave mode, as the RC8 does.
//! - Error codes the reference does not pin down are choices of this
//!   simulator: `E_INVALIDARG` for a bad pose (length, type, position
//!   limit), `E_ACCESSDENIED` for slave mode without the arm, or for a
//!   TakeArm while another client holds it.
//! - UDP retransmissions (same `reserved`, new serial) get the cached reply
//!   with the new serial and are not executed again. A TCP client that
//!   disconnects, or a UDP peer that sends Service_Stop, loses its slave
//!   mode and the arm.
//! - Not modelled: P/T poses, mode 0 buffering, I/O send/receive formats,
//!   idle UDP peer expiry, InvokeTimeout.

use std::collections::HashMap;
use std::io::{self, Read, Write};
use std::net::{Ipv4Addr, Ipv6Addr, Shutdown, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use super::codec::{self, Decoded, MAX_UDP_FRAME_LEN};
use super::error::DecodeError;
use super::message::{FuncId, Hresult, Reply, Request};
use super::session::{ArmLimits, J_POSE_LEN};
use super::variant::Variant;

/// The controller handle the simulator hands out.
pub const CONTROLLER_HANDLE: i32 = 1;
/// The robot handle the simulator hands out.
pub const ROBOT_HANDLE: i32 = 2;
/// UDP peers served at once (Denso: 20); more get `E_MAX_CONNECT`.
pub const MAX_UDP_PEERS: usize = 20;
/// Smallest accepted `WDT` heartbeat period (Denso: 80 ms) \[s\].
pub const MIN_WDT: Duration = Duration::from_millis(80);

/// How the simulated controller behaves.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSettings {
    /// Controller slave cycle \[s\]. Default 8 ms (RC8).
    pub cycle: Duration,
    /// Longest gap between two slvMove requests before the late-command
    /// error \[s\]. The RC8's real deadline is undocumented; the default
    /// 200 ms is lenient so loaded CI machines do not trip it.
    pub late_command_deadline: Duration,
    /// Joint limits of the simulated arm. Default [`ArmLimits::vs050`].
    pub limits: ArmLimits,
    /// Joints at start-up \[rad\]. Default all zero (inside the VS050 limits).
    pub initial_joints: Vec<f64>,
    /// How long `Motor` on takes \[s\]; with `WDT` set, heartbeats are sent
    /// meanwhile. Default 0.
    pub motor_on_delay: Duration,
    /// Slack on the per-cycle step bound \[deg\]. Default 1e-6.
    pub step_tolerance_deg: f64,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            cycle: Duration::from_millis(8),
            late_command_deadline: Duration::from_millis(200),
            limits: ArmLimits::vs050(),
            initial_joints: vec![0.0; 6],
            motor_on_delay: Duration::ZERO,
            step_tolerance_deg: 1e-6,
        }
    }
}

/// A snapshot of the simulated controller.
#[derive(Debug, Clone, PartialEq)]
pub struct SimStatus {
    /// Measured joints J1..J6 (as many as the limits have) \[rad\].
    pub joints: Vec<f64>,
    /// Motor power.
    pub motor_on: bool,
    /// Some client holds the arm.
    pub arm_taken: bool,
    /// The slave mode word in force, if in slave mode.
    pub slave_mode: Option<i32>,
    /// Requests executed (UDP retransmissions answered from cache excluded).
    pub requests_executed: u64,
    /// TCP connections accepted so far, the current one included.
    pub tcp_connections: u64,
    /// TCP connections that have ended and been cleaned up.
    pub tcp_connections_closed: u64,
}

/// Who holds the arm or a slave mode: one TCP connection or one UDP peer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Owner {
    Tcp(u64),
    Udp(SocketAddr),
}

#[derive(Debug)]
struct Slave {
    mode: i32,
    epoch: Instant,
    /// Index of the cycle that consumed the last target.
    last_tick: u64,
    /// When the previous slvMove arrived.
    last_command: Option<Instant>,
    /// 0x102 only: the newest target \[deg\], the cycle it arrived in, and when.
    buffered: Option<([f64; J_POSE_LEN], u64, Instant)>,
    /// 0x102 only: arrival time of the last consumed target.
    last_consumed: Option<Instant>,
}

#[derive(Debug)]
struct Robot {
    joints_deg: [f64; J_POSE_LEN],
    motor_on: bool,
    arm: Option<Owner>,
    slave: Option<Slave>,
    /// 0x102: a slave-mode error found between requests, reported by the next slvMove.
    fault: Option<Hresult>,
    started: Instant,
}

struct Shared {
    settings: SimSettings,
    lower_deg: Vec<f64>,
    upper_deg: Vec<f64>,
    /// Per-cycle step bound \[deg\].
    max_step_deg: Vec<f64>,
    robot: Mutex<Robot>,
    stop: AtomicBool,
    active_tcp: Mutex<Option<TcpStream>>,
    executed: AtomicU64,
    tcp_connections: AtomicU64,
    tcp_closed: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Handle to a running simulated controller; shuts it down on drop.
pub struct SimController {
    tcp_addr: SocketAddr,
    udp_addr: SocketAddr,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for SimController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimController")
            .field("tcp_addr", &self.tcp_addr)
            .field("udp_addr", &self.udp_addr)
            .finish()
    }
}

impl SimController {
    /// Binds TCP and UDP on `addr` and starts serving.
    ///
    /// Fails with `InvalidInput` if the settings are inconsistent.
    pub fn start(addr: SocketAddr, settings: SimSettings) -> io::Result<SimController> {
        validate(&settings)?;
        let listener = TcpListener::bind(addr)?;
        let tcp_addr = listener.local_addr()?;
        let udp = UdpSocket::bind(tcp_addr).or_else(|_| UdpSocket::bind(addr))?;
        let udp_addr = udp.local_addr()?;
        let shared = Arc::new(Shared::new(settings));
        let tcp_shared = Arc::clone(&shared);
        let udp_shared = Arc::clone(&shared);
        let threads = vec![
            thread::Builder::new()
                .name("bcap-sim-tcp".into())
                .spawn(move || tcp_loop(&tcp_shared, &listener))?,
            thread::Builder::new()
                .name("bcap-sim-udp".into())
                .spawn(move || udp_loop(&udp_shared, &udp))?,
        ];
        Ok(SimController {
            tcp_addr,
            udp_addr,
            shared,
            threads,
        })
    }

    /// The bound TCP address.
    pub fn tcp_addr(&self) -> SocketAddr {
        self.tcp_addr
    }

    /// The bound UDP address.
    pub fn udp_addr(&self) -> SocketAddr {
        self.udp_addr
    }

    /// A snapshot of the robot and counters.
    pub fn status(&self) -> SimStatus {
        let dof = self.shared.settings.limits.dof();
        let mut robot = lock(&self.shared.robot);
        advance(&mut robot, &self.shared, Instant::now());
        SimStatus {
            joints: robot.joints_deg[..dof]
                .iter()
                .map(|d| d.to_radians())
                .collect(),
            motor_on: robot.motor_on,
            arm_taken: robot.arm.is_some(),
            slave_mode: robot.slave.as_ref().map(|s| s.mode),
            requests_executed: self.shared.executed.load(Ordering::SeqCst),
            tcp_connections: self.shared.tcp_connections.load(Ordering::SeqCst),
            tcp_connections_closed: self.shared.tcp_closed.load(Ordering::SeqCst),
        }
    }

    /// Stops serving, closes any open connection and joins both threads.
    pub fn shutdown(mut self) {
        self.stop_and_join();
    }

    fn stop_and_join(&mut self) {
        if self.threads.is_empty() {
            return;
        }
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(stream) = lock(&self.shared.active_tcp).take() {
            let _ = stream.shutdown(Shutdown::Both);
        }
        let _ = TcpStream::connect_timeout(&wake_addr(self.tcp_addr), Duration::from_secs(1));
        if let Ok(socket) = UdpSocket::bind(unspecified(self.udp_addr)) {
            let _ = socket.send_to(&[], wake_addr(self.udp_addr));
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for SimController {
    fn drop(&mut self) {
        self.stop_and_join();
    }
}

fn validate(settings: &SimSettings) -> io::Result<()> {
    let invalid = |msg: &str| Err(io::Error::new(io::ErrorKind::InvalidInput, msg.to_owned()));
    if settings.limits.validate().is_err() {
        return invalid("inconsistent joint limits");
    }
    if settings.initial_joints.len() != settings.limits.dof() {
        return invalid("initial_joints must have one value per joint");
    }
    if settings.cycle.is_zero() {
        return invalid("cycle must be greater than zero");
    }
    Ok(())
}

/// Where to send a wake-up: loopback if the socket is bound to "any".
fn wake_addr(addr: SocketAddr) -> SocketAddr {
    match addr {
        SocketAddr::V4(a) if a.ip().is_unspecified() => (Ipv4Addr::LOCALHOST, a.port()).into(),
        SocketAddr::V6(a) if a.ip().is_unspecified() => (Ipv6Addr::LOCALHOST, a.port()).into(),
        other => other,
    }
}

fn unspecified(addr: SocketAddr) -> SocketAddr {
    match addr {
        SocketAddr::V4(_) => (Ipv4Addr::UNSPECIFIED, 0).into(),
        SocketAddr::V6(_) => (Ipv6Addr::UNSPECIFIED, 0).into(),
    }
}

impl Shared {
    fn new(settings: SimSettings) -> Shared {
        let limits = &settings.limits;
        let cycle = settings.cycle.as_secs_f64();
        let mut joints_deg = [0.0; J_POSE_LEN];
        for (d, q) in joints_deg.iter_mut().zip(&settings.initial_joints) {
            *d = q.to_degrees();
        }
        Shared {
            lower_deg: limits.lower.iter().map(|q| q.to_degrees()).collect(),
            upper_deg: limits.upper.iter().map(|q| q.to_degrees()).collect(),
            max_step_deg: limits
                .velocity
                .iter()
                .map(|v| (v * cycle).to_degrees())
                .collect(),
            robot: Mutex::new(Robot {
                joints_deg,
                motor_on: false,
                arm: None,
                slave: None,
                fault: None,
                started: Instant::now(),
            }),
            settings,
            stop: AtomicBool::new(false),
            active_tcp: Mutex::new(None),
            executed: AtomicU64::new(0),
            tcp_connections: AtomicU64::new(0),
            tcp_closed: AtomicU64::new(0),
        }
    }

    fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    fn cycle_index(&self, epoch: Instant, at: Instant) -> u64 {
        let nanos = at.saturating_duration_since(epoch).as_nanos();
        (nanos / self.settings.cycle.as_nanos().max(1)) as u64
    }
}

// -------------------------------------------------------------- connections

/// Objects one connection (TCP) or peer (UDP) has opened.
struct Conn {
    owner: Owner,
    controller_open: bool,
    robot_open: bool,
    wdt: Option<Duration>,
}

impl Conn {
    fn new(owner: Owner) -> Conn {
        Conn {
            owner,
            controller_open: false,
            robot_open: false,
            wdt: None,
        }
    }
}

/// Leaves slave mode and frees the arm if `owner` holds them.
fn release_owner(shared: &Shared, owner: Owner) {
    let mut robot = lock(&shared.robot);
    if robot.arm == Some(owner) {
        robot.arm = None;
        robot.slave = None;
    }
}

fn tcp_loop(shared: &Shared, listener: &TcpListener) {
    let mut next_id = 0u64;
    while !shared.stopping() {
        let stream = match listener.accept() {
            Ok((stream, _)) => stream,
            Err(_) => {
                // e.g. out of descriptors: back off instead of spinning.
                thread::sleep(Duration::from_millis(10));
                continue;
            }
        };
        if shared.stopping() {
            return;
        }
        next_id += 1;
        shared.tcp_connections.fetch_add(1, Ordering::SeqCst);
        if let Ok(clone) = stream.try_clone() {
            *lock(&shared.active_tcp) = Some(clone);
        }
        // Re-check after publishing the clone: shutdown() may have missed it.
        if !shared.stopping() {
            serve_tcp(shared, stream, next_id);
        }
        lock(&shared.active_tcp).take();
        release_owner(shared, Owner::Tcp(next_id));
        shared.tcp_closed.fetch_add(1, Ordering::SeqCst);
    }
}

/// Serves one TCP client until it closes, sends garbage, or the sim stops.
fn serve_tcp(shared: &Shared, mut stream: TcpStream, id: u64) {
    let _ = stream.set_nodelay(true);
    let _ = stream.set_write_timeout(Some(Duration::from_secs(2)));
    let mut conn = Conn::new(Owner::Tcp(id));
    let mut rx: Vec<u8> = Vec::with_capacity(1024);
    let mut chunk = [0u8; 4096];
    loop {
        match codec::decode_request(&rx) {
            Ok(Decoded::Complete { message, consumed }) => {
                rx.drain(..consumed);
                let mut writer = stream_writer(&stream);
                let reply = handle(shared, &mut conn, &message, &mut writer);
                if send_tcp(&stream, &reply).is_err() {
                    return;
                }
                continue;
            }
            Ok(Decoded::Incomplete { .. }) => {}
            Err(DecodeError::UnknownFunction { serial, .. }) => {
                let Ok(Some(len)) = codec::frame_len(&rx) else {
                    return;
                };
                rx.drain(..len);
                if send_tcp(&stream, &bare(serial, Hresult::E_INVALIDARG)).is_err() {
                    return;
                }
                continue;
            }
            Err(_) => return, // out of step: drop the connection
        }
        match stream.read(&mut chunk) {
            Ok(0) | Err(_) => return,
            Ok(n) => rx.extend_from_slice(&chunk[..n]),
        }
        if shared.stopping() {
            return;
        }
    }
}

fn send_tcp(mut stream: &TcpStream, reply: &Reply) -> io::Result<()> {
    let mut buf = Vec::with_capacity(128);
    codec::encode_reply(reply, &mut buf).map_err(|_| io::ErrorKind::InvalidData)?;
    stream.write_all(&buf)
}

/// A heartbeat sender writing `S_EXECUTING` frames to a TCP stream.
fn stream_writer(stream: &TcpStream) -> impl FnMut(&Reply) + '_ {
    move |reply| {
        let mut s = stream;
        let mut buf = Vec::with_capacity(16);
        if codec::encode_reply(reply, &mut buf).is_ok() {
            let _ = s.write_all(&buf);
        }
    }
}

/// UDP state per peer: its objects and the cached last reply.
struct Peer {
    conn: Conn,
    /// Effective `reserved` (first-transmission serial) of the cached request.
    cached_key: Option<u16>,
    cached_reply: Vec<u8>,
}

fn udp_loop(shared: &Shared, socket: &UdpSocket) {
    // Safety net for the stop flag should the wake-up datagram go missing.
    let _ = socket.set_read_timeout(Some(Duration::from_millis(500)));
    let mut peers: HashMap<SocketAddr, Peer> = HashMap::new();
    let mut buf = [0u8; 2048];
    while !shared.stopping() {
        let Ok((n, from)) = socket.recv_from(&mut buf) else {
            continue; // timeout, or ICMP port-unreachable from a vanished peer
        };
        if shared.stopping() {
            return;
        }
        serve_datagram(shared, socket, &mut peers, &buf[..n], from);
    }
}

fn serve_datagram(
    shared: &Shared,
    socket: &UdpSocket,
    peers: &mut HashMap<SocketAddr, Peer>,
    datagram: &[u8],
    from: SocketAddr,
) {
    if datagram.len() > MAX_UDP_FRAME_LEN {
        return; // Denso drops oversized datagrams
    }
    let request = match codec::decode_request(datagram) {
        Ok(Decoded::Complete { message, consumed }) if consumed == datagram.len() => message,
        Err(DecodeError::UnknownFunction { serial, .. }) => {
            send_udp(socket, from, &bare(serial, Hresult::E_INVALIDARG));
            return;
        }
        _ => return, // malformed datagrams are dropped, as Denso's server does
    };
    if !peers.contains_key(&from) && peers.len() >= MAX_UDP_PEERS {
        send_udp(socket, from, &bare(request.serial, Hresult::E_MAX_CONNECT));
        return;
    }
    let peer = peers.entry(from).or_insert_with(|| Peer {
        conn: Conn::new(Owner::Udp(from)),
        cached_key: None,
        cached_reply: Vec::new(),
    });
    let key = if request.reserved == 0 {
        request.serial
    } else {
        request.reserved
    };
    if peer.cached_key == Some(key) && peer.cached_reply.len() >= codec::MIN_FRAME_LEN {
        peer.cached_reply[5..7].copy_from_slice(&request.serial.to_le_bytes());
        let _ = socket.send_to(&peer.cached_reply, from);
        return;
    }
    let mut heartbeat = |r: &Reply| send_udp(socket, from, r);
    let reply = handle(shared, &mut peer.conn, &request, &mut heartbeat);
    let mut bytes = Vec::with_capacity(128);
    if codec::encode_reply(&reply, &mut bytes).is_err() || bytes.len() > MAX_UDP_FRAME_LEN {
        bytes.clear();
        let _ = codec::encode_reply(&bare(request.serial, Hresult::E_TOO_MUCH_DATA), &mut bytes);
    }
    let _ = socket.send_to(&bytes, from);
    if request.func == FuncId::ServiceStop {
        peers.remove(&from);
        release_owner(shared, Owner::Udp(from));
    } else {
        peer.cached_key = Some(key);
        peer.cached_reply = bytes;
    }
}

fn send_udp(socket: &UdpSocket, to: SocketAddr, reply: &Reply) {
    let mut buf = Vec::with_capacity(64);
    if codec::encode_reply(reply, &mut buf).is_ok() {
        let _ = socket.send_to(&buf, to);
    }
}

// -------------------------------------------------------------- dispatch

/// A reply with no value.
fn bare(serial: u16, hresult: Hresult) -> Reply {
    Reply {
        serial,
        reserved: 0,
        hresult,
        args: Vec::new(),
    }
}

/// What a handler produced: the code and, for value-returning functions, the value.
type Outcome = Result<Option<Variant>, Hresult>;

/// Executes one request and builds its reply.
fn handle(
    shared: &Shared,
    conn: &mut Conn,
    req: &Request,
    heartbeat: &mut dyn FnMut(&Reply),
) -> Reply {
    shared.executed.fetch_add(1, Ordering::SeqCst);
    let mut beat = || heartbeat(&bare(req.serial, Hresult::S_EXECUTING));
    let returns_value = matches!(
        req.func,
        FuncId::ControllerConnect | FuncId::ControllerGetRobot | FuncId::RobotExecute
    );
    let outcome: Outcome = match req.func {
        FuncId::ServiceStart => service_start(conn, &req.args).map(|()| None),
        FuncId::ServiceStop => {
            close_all(shared, conn);
            Ok(None)
        }
        FuncId::ControllerConnect => controller_connect(conn, &req.args).map(Some),
        FuncId::ControllerDisconnect => {
            controller_disconnect(shared, conn, &req.args).map(|()| None)
        }
        FuncId::ControllerGetRobot => controller_get_robot(conn, &req.args).map(Some),
        FuncId::RobotExecute => robot_execute(shared, conn, &req.args, &mut beat).map(Some),
        FuncId::RobotRelease => robot_release(shared, conn, &req.args).map(|()| None),
        _ => return bare(req.serial, Hresult::E_NOTIMPL),
    };
    let (hresult, value) = match outcome {
        Ok(v) => (Hresult::S_OK, v),
        Err(hr) => (hr, None),
    };
    let args = match (returns_value, value) {
        (true, v) => vec![v.unwrap_or(Variant::Empty)],
        (false, _) => Vec::new(),
    };
    Reply {
        serial: req.serial,
        reserved: 0,
        hresult,
        args,
    }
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

/// Parses `WDT=<ms>` from a comma-separated option list (keys ignore case/spaces).
fn service_start(conn: &mut Conn, args: &[Variant]) -> Result<(), Hresult> {
    let option = if args.is_empty() { "" } else { bstr(args, 0)? };
    conn.wdt = None;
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
                conn.wdt = Some(d);
            }
        }
    }
    Ok(())
}

fn close_all(shared: &Shared, conn: &mut Conn) {
    conn.robot_open = false;
    conn.controller_open = false;
    release_owner(shared, conn.owner);
}

fn controller_connect(conn: &mut Conn, args: &[Variant]) -> Result<Variant, Hresult> {
    expect_argc(args, 4)?;
    for i in [0, 2, 3] {
        bstr(args, i)?;
    }
    let provider = bstr(args, 1)?;
    let known = ["CaoProv.DENSO.VRC", "CaoProv.DENSO.RC8"];
    if !known.iter().any(|p| p.eq_ignore_ascii_case(provider)) {
        return Err(Hresult::E_INVALIDARG);
    }
    conn.controller_open = true;
    Ok(Variant::I4(CONTROLLER_HANDLE))
}

fn controller_disconnect(
    shared: &Shared,
    conn: &mut Conn,
    args: &[Variant],
) -> Result<(), Hresult> {
    expect_argc(args, 1)?;
    if i4(args, 0)? != CONTROLLER_HANDLE || !conn.controller_open {
        return Err(Hresult::E_HANDLE);
    }
    close_all(shared, conn);
    Ok(())
}

fn controller_get_robot(conn: &mut Conn, args: &[Variant]) -> Result<Variant, Hresult> {
    expect_argc(args, 3)?;
    if i4(args, 0)? != CONTROLLER_HANDLE || !conn.controller_open {
        return Err(Hresult::E_HANDLE);
    }
    let name = bstr(args, 1)?;
    bstr(args, 2)?;
    if !(name.is_empty() || name.eq_ignore_ascii_case("Arm")) {
        return Err(Hresult::E_INVALIDARG);
    }
    conn.robot_open = true;
    Ok(Variant::I4(ROBOT_HANDLE))
}

fn robot_release(shared: &Shared, conn: &mut Conn, args: &[Variant]) -> Result<(), Hresult> {
    expect_argc(args, 1)?;
    if i4(args, 0)? != ROBOT_HANDLE || !conn.robot_open {
        return Err(Hresult::E_HANDLE);
    }
    conn.robot_open = false;
    release_owner(shared, conn.owner);
    Ok(())
}

fn robot_execute(
    shared: &Shared,
    conn: &mut Conn,
    args: &[Variant],
    beat: &mut dyn FnMut(),
) -> Result<Variant, Hresult> {
    expect_argc(args, 3)?;
    if i4(args, 0)? != ROBOT_HANDLE || !conn.robot_open {
        return Err(Hresult::E_HANDLE);
    }
    let command = bstr(args, 1)?;
    let param = &args[2];
    let owner = conn.owner;
    let empty = Ok(Variant::Empty);
    match command {
        "slvMove" => slv_move(shared, owner, param),
        "slvChangeMode" => change_mode(shared, owner, param).and(empty),
        "TakeArm" => take_arm(shared, owner, param).and(empty),
        "GiveArm" => give_arm(shared, owner).and(empty),
        "Motor" => motor(shared, conn, param, beat).and(empty),
        "CurJnt" => Ok(current_joints(shared, false)),
        "HighCurJntEx" => Ok(current_joints(shared, true)),
        "slvSendFormat" => format_is(param, 0x0000).and(empty),
        "slvRecvFormat" => format_is(param, 0x0002).and(empty),
        _ => Err(Hresult::E_INVALIDARG),
    }
}

fn format_is(param: &Variant, supported: i32) -> Result<(), Hresult> {
    match param.as_i4() {
        Some(f) if f == supported => Ok(()),
        _ => Err(Hresult::E_INVALIDARG),
    }
}

fn take_arm(shared: &Shared, owner: Owner, param: &Variant) -> Result<(), Hresult> {
    let valid = match param {
        Variant::Empty => true,
        Variant::I4Array(a) => matches!(a.as_slice(), [0] | [0, _]),
        _ => false,
    };
    if !valid {
        return Err(Hresult::E_INVALIDARG);
    }
    let mut robot = lock(&shared.robot);
    match robot.arm {
        Some(other) if other != owner => Err(Hresult::E_ACCESSDENIED),
        _ => {
            robot.arm = Some(owner);
            Ok(())
        }
    }
}

fn give_arm(shared: &Shared, owner: Owner) -> Result<(), Hresult> {
    release_owner(shared, owner);
    Ok(())
}

/// `Motor`: I4 array `[state, wait]` or a plain I4 state.
fn motor(
    shared: &Shared,
    conn: &Conn,
    param: &Variant,
    beat: &mut dyn FnMut(),
) -> Result<(), Hresult> {
    let state = match param {
        Variant::I4(s) => *s,
        Variant::I4Array(a) if !a.is_empty() && a.len() <= 2 => a[0],
        _ => return Err(Hresult::E_INVALIDARG),
    };
    if state == 0 {
        let mut robot = lock(&shared.robot);
        robot.motor_on = false;
        robot.slave = None;
        return Ok(());
    }
    wait_with_heartbeats(shared.settings.motor_on_delay, conn.wdt, beat);
    lock(&shared.robot).motor_on = true;
    Ok(())
}

/// Sleeps `total`, calling `beat` every `wdt` meanwhile (models a long call).
fn wait_with_heartbeats(total: Duration, wdt: Option<Duration>, beat: &mut dyn FnMut()) {
    let end = Instant::now() + total;
    loop {
        let left = end.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return;
        }
        match wdt {
            Some(period) if period < left => {
                thread::sleep(period);
                beat();
            }
            _ => thread::sleep(left),
        }
    }
}

fn current_joints(shared: &Shared, with_time: bool) -> Variant {
    let mut robot = lock(&shared.robot);
    advance(&mut robot, shared, Instant::now());
    let mut values = Vec::with_capacity(J_POSE_LEN + 1);
    if with_time {
        values.push(robot.started.elapsed().as_secs_f64() * 1000.0);
    }
    values.extend_from_slice(&robot.joints_deg);
    Variant::R8Array(values)
}

fn change_mode(shared: &Shared, owner: Owner, param: &Variant) -> Result<(), Hresult> {
    let mode = param.as_i4().ok_or(Hresult::E_INVALIDARG)?;
    let mut robot = lock(&shared.robot);
    if mode == 0 {
        advance(&mut robot, shared, Instant::now());
        robot.slave = None;
        robot.fault = None;
        return Ok(());
    }
    if mode != 0x202 && mode != 0x102 {
        return Err(Hresult::E_INVALIDARG);
    }
    if robot.arm != Some(owner) {
        return Err(Hresult::E_ACCESSDENIED);
    }
    if !robot.motor_on {
        return Err(Hresult::E_MOTOR_OFF);
    }
    robot.fault = None;
    robot.slave = Some(Slave {
        mode,
        epoch: Instant::now(),
        last_tick: 0,
        last_command: None,
        buffered: None,
        last_consumed: None,
    });
    Ok(())
}

/// `slvMove`: validate, then consume (0x202, at the next cycle) or buffer (0x102).
fn slv_move(shared: &Shared, owner: Owner, param: &Variant) -> Result<Variant, Hresult> {
    let arrived = Instant::now();
    let mut robot = lock(&shared.robot);
    let result = slv_move_locked(shared, &mut robot, owner, param, arrived);
    if result.is_err() {
        robot.slave = None; // "returns to 0 on error"
    }
    let wait_until = result?;
    drop(robot);
    if let Some(at) = wait_until {
        thread::sleep(at.saturating_duration_since(Instant::now()));
    }
    let robot = lock(&shared.robot);
    Ok(Variant::R8Array(robot.joints_deg.to_vec()))
}

/// Applies one slvMove; returns when the reply may leave (0x202) or `None` (0x102).
fn slv_move_locked(
    shared: &Shared,
    robot: &mut Robot,
    owner: Owner,
    param: &Variant,
    arrived: Instant,
) -> Result<Option<Instant>, Hresult> {
    advance(robot, shared, arrived);
    if robot.slave.is_none() {
        return Err(robot.fault.take().unwrap_or(Hresult::E_NOT_IN_SLAVE_MODE));
    }
    if robot.arm != Some(owner) {
        return Err(Hresult::E_ACCESSDENIED);
    }
    let target = parse_pose(shared, param)?;
    let current = robot.joints_deg;
    let Some(slave) = robot.slave.as_mut() else {
        return Err(Hresult::E_NOT_IN_SLAVE_MODE);
    };
    slave.last_command = Some(arrived);
    let tick = shared.cycle_index(slave.epoch, arrived);
    if slave.mode == 0x102 {
        slave.buffered = Some((target, tick, arrived));
        return Ok(None);
    }
    check_step(shared, &current, &target, 1.0)?;
    let next = tick.max(slave.last_tick) + 1;
    slave.last_tick = next;
    let due = u32::try_from(next)
        .ok()
        .and_then(|n| shared.settings.cycle.checked_mul(n))
        .and_then(|d| slave.epoch.checked_add(d))
        .unwrap_or(arrived);
    robot.joints_deg = target;
    Ok(Some(due))
}

/// Brings the model up to `now`: consumes a buffered 0x102 target, then
/// raises the late-command fault if the last slvMove is older than the deadline.
fn advance(robot: &mut Robot, shared: &Shared, now: Instant) {
    consume_buffered(robot, shared, now);
    let deadline = shared.settings.late_command_deadline;
    let late = robot
        .slave
        .as_ref()
        .and_then(|s| s.last_command)
        .is_some_and(|last| now.saturating_duration_since(last) > deadline);
    if late {
        robot.slave = None;
        robot.fault = Some(Hresult::E_SLAVE_COMMAND_LATE);
    }
}

/// 0x102: a buffered target from an earlier cycle has been consumed by now.
fn consume_buffered(robot: &mut Robot, shared: &Shared, now: Instant) {
    let Some(slave) = robot.slave.as_mut() else {
        return;
    };
    let Some((target, tick, arrived)) = slave.buffered else {
        return;
    };
    if shared.cycle_index(slave.epoch, now) <= tick {
        return;
    }
    slave.buffered = None;
    slave.last_tick = tick + 1;
    // The caller's clock is not the controller's: allow the step the caller's
    // own arrival gap implies, clamped to 1..=2 cycles.
    let cycle = shared.settings.cycle.as_secs_f64();
    let gap = slave.last_consumed.map_or(cycle, |prev| {
        arrived.saturating_duration_since(prev).as_secs_f64()
    });
    slave.last_consumed = Some(arrived);
    let cycles = (gap / cycle).clamp(1.0, 2.0);
    if let Err(hr) = check_step(shared, &robot.joints_deg, &target, cycles) {
        // The controller stops on the bad step; the next slvMove reports it.
        robot.slave = None;
        robot.fault = Some(hr);
        return;
    }
    robot.joints_deg = target;
}

/// A J pose: `VT_R8` array of 8 finite values, J1..J(dof) inside the limits \[deg\].
fn parse_pose(shared: &Shared, param: &Variant) -> Result<[f64; J_POSE_LEN], Hresult> {
    let values = param.as_r8_slice().ok_or(Hresult::E_INVALIDARG)?;
    let mut pose = [0.0; J_POSE_LEN];
    if values.len() != J_POSE_LEN || !values.iter().all(|v| v.is_finite()) {
        return Err(Hresult::E_INVALIDARG);
    }
    pose.copy_from_slice(values);
    let inside = pose
        .iter()
        .zip(shared.lower_deg.iter().zip(&shared.upper_deg))
        .all(|(q, (lo, hi))| q >= lo && q <= hi);
    if !inside {
        return Err(Hresult::E_INVALIDARG);
    }
    Ok(pose)
}

/// Every joint may move at most `velocity × cycle × cycles` per consumed target.
fn check_step(
    shared: &Shared,
    from: &[f64; J_POSE_LEN],
    to: &[f64; J_POSE_LEN],
    cycles: f64,
) -> Result<(), Hresult> {
    let tolerance = shared.settings.step_tolerance_deg;
    for (joint, max) in shared.max_step_deg.iter().enumerate() {
        if (to[joint] - from[joint]).abs() > max * cycles + tolerance {
            return Err(Hresult::joint_velocity_too_large(joint as u8 + 1));
        }
    }
    Ok(())
}

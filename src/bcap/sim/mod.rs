//! A simulated RC8 controller with a VS050 arm, serving b-CAP on TCP and UDP.
//!
//! Two parts:
//! - [`Controller`] (module [`controller`]): the controller as a pure state
//!   machine, `handle(conn, request, now) -> Response`, with an injected
//!   clock. No sockets, no `Instant::now`, no sleeping: mode and timing
//!   tests drive it with a fake clock.
//! - [`SimController`]: the socket transport around it. It binds a TCP
//!   listener and a UDP socket on the caller's address (`127.0.0.1:0` in
//!   tests; the UDP socket takes the TCP port when it is free). Each TCP
//!   client gets its own thread (at most [`SimSettings::max_tcp_clients`],
//!   20 like Denso's server library; more are closed at once), with a
//!   frame timeout ([`SimSettings::frame_timeout`]: a frame must arrive
//!   whole within it of its first byte) and an idle timeout; one UDP thread
//!   serves every peer and holds delayed replies (0x202, slow Motor on) in
//!   a schedule rather than sleeping, so one peer never blocks another.
//!   Both transports drive one shared robot, as the ROS driver's two
//!   connections do. [`SimController::shutdown`] (or dropping the handle)
//!   closes every connection and joins every thread.
//!
//! What is modelled (protocol reference, sections 4-8):
//! - Service_Start/Stop (with the `WDT` heartbeat option), Controller_Connect
//!   (provider from [`SimSettings::providers`], default `CaoProv.DENSO.VRC`
//!   only, any case), Controller_Disconnect, Controller_GetRobot (name `""`
//!   or `"Arm"`), Robot_Release, Controller_GetVariable `@ERROR_CODE`,
//!   Robot_GetVariable `@CURRENT_ANGLE` and `@SERVO_ON`,
//!   Variable_GetValue/PutValue/Release, Controller_Execute `ClearError`,
//!   `GetCurErrorInfo`, `GetErrorDescription`; Robot_Execute `TakeArm`,
//!   `GiveArm`, `Motor`, `CurJnt`, `HighCurJntEx`, `CurPos`,
//!   `slvSendFormat` (0, HandIO, MiniIO), `slvRecvFormat` (pose kinds 1..5
//!   with timestamp, HandIO, MiniIO and current bits; UserIO is not
//!   modelled), `slvChangeMode` and `slvMove`.
//!   Other known functions get `E_NOTIMPL`, unknown ids `E_INVALIDARG`,
//!   both with argc 0; value-returning functions always answer with argc 1
//!   (`VT_EMPTY` on failure), like Denso's server library.
//! - Slave modes: word = mode bits | pose type (1 = P, 2 = J, 3 = T).
//!   Mode 0 (0x00n) queues up to [`SimSettings::buffer_len`] targets and
//!   answers `E_BUF_FULL` beyond (slave mode continues); 0x10n keeps the
//!   newest target only (the overwritten ones count as dropped) and replies
//!   at once with the pose before the new target is consumed; 0x20n holds
//!   the reply until the cycle that takes the target. Each cycle consumes
//!   at most one target; a target may move a joint by at most
//!   `velocity × cycle` (0x10n: `velocity × gap`, gap = time between the
//!   arrivals of the two consumed targets clamped to 1..=2 cycles, so the
//!   caller's clock jitter does not trip it); the measured pose then
//!   equals the target (ideal tracking). P and T targets are solved to
//!   joints with the VS050 model; P and T replies are its forward
//!   kinematics (figure always 0).
//! - A cycle that finds no target once [`SimSettings::late_command_deadline`]
//!   has passed since the last slvMove raises the late-command error
//!   0x84201482: the robot leaves slave mode, the error is latched
//!   (`@ERROR_CODE`, motor off, Motor on and slvChangeMode refused with that
//!   code until `ClearError`), and the next slvMove reports it. A step too
//!   large does the same; a malformed pose only ends slave mode.
//! - Error codes the reference does not pin down are choices of this
//!   simulator: `E_INVALIDARG` for a bad pose (length, type, position
//!   limit), `E_ACCESSDENIED` for slave mode without the arm, for a TakeArm
//!   while another client holds it, and for Controller_Execute in slave mode.
//! - One owner per arm, as an RC8 gives the arm to one TakeArm: while a
//!   connection holds the arm, every Robot_Execute from another connection
//!   that would change the arm or its session (`slvMove`, `slvChangeMode`,
//!   `Motor`, `slvSendFormat`, `slvRecvFormat`, `TakeArm`, `GiveArm`), a
//!   `@SERVO_ON` write and Controller_Execute are answered `E_ACCESSDENIED`
//!   and change nothing: the owner's slave mode, motor, formats and latched
//!   error stay as they were. Reading (`CurJnt`, `HighCurJntEx`, `CurPos`,
//!   variables) stays open to all. The RC8's own code for a stranger's call
//!   is not in the reference; `E_ACCESSDENIED` is this simulator's choice.
//! - Malformed input: a TCP frame whose envelope (SOH, length, EOT) is sound
//!   but whose body is not gets an `E_INVALIDPACKET` reply with its serial
//!   and the connection goes on; a broken envelope closes the connection
//!   (the stream is out of step). A malformed UDP datagram that starts with
//!   SOH and carries a serial gets `E_INVALIDPACKET`; others are dropped.
//! - UDP retransmissions (same `reserved`, new serial) get the cached reply
//!   with the new serial and are not executed again; one arriving while the
//!   first is still held (0x202) is ignored. Up to 20 UDP peers; when full,
//!   a peer idle for 10 s loses its slot, otherwise `E_MAX_CONNECT`. A TCP
//!   client that disconnects, or a UDP peer that sends Service_Stop, loses
//!   its slave mode and the arm.
//! - [`SimController::set_frozen`] makes the controller stop answering
//!   (requests are read and dropped, not executed), as a controller stopped
//!   with SIGSTOP or behind a dead switch would look.
//! - Not modelled: UserIO, the real P/T figure, InvokeTimeout,
//!   acceleration limits, servo lag (tracking is ideal).

pub mod controller;

use std::collections::HashMap;
use std::io::{self, Read, Write};
use std::net::{Ipv4Addr, Ipv6Addr, Shutdown, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

pub use controller::{
    CONTROLLER_HANDLE, CURRENT_ANGLE_VARIABLE, ConnId, Controller, ERROR_CODE_VARIABLE, MIN_WDT,
    ROBOT_HANDLE, Response, SERVO_ON_VARIABLE, SimError, SimSettings, SimStatus,
};

use super::codec::{self, Decoded, MAX_UDP_FRAME_LEN};
use super::error::DecodeError;
use super::message::{Hresult, Reply, Request};

/// UDP peers served at once (Denso: 20); more get `E_MAX_CONNECT`.
pub const MAX_UDP_PEERS: usize = 20;
/// A UDP peer idle this long may lose its slot to a new one (Denso: 10 s) \[s\].
pub const UDP_PEER_IDLE: Duration = Duration::from_secs(10);

struct Shared {
    controller: Mutex<Controller>,
    epoch: Instant,
    stop: AtomicBool,
    frozen: AtomicBool,
    next_conn: AtomicU64,
    tcp_streams: Mutex<HashMap<u64, TcpStream>>,
    tcp_threads: Mutex<Vec<JoinHandle<()>>>,
    tcp_active: AtomicUsize,
    tcp_connections: AtomicU64,
    tcp_closed: AtomicU64,
    malformed: AtomicU64,
    timed_out: AtomicU64,
    max_tcp: usize,
    frame_timeout: Duration,
    idle_timeout: Duration,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Shared {
    fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    fn frozen(&self) -> bool {
        self.frozen.load(Ordering::SeqCst)
    }

    /// The controller clock \[s\].
    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    fn new_conn(&self) -> ConnId {
        ConnId(self.next_conn.fetch_add(1, Ordering::SeqCst) + 1)
    }

    fn handle(&self, conn: ConnId, req: &Request) -> Response {
        let now = self.now();
        lock(&self.controller).handle(conn, req, now)
    }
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
    /// Fails with `InvalidInput` if the settings are inconsistent
    /// ([`SimSettings::validate`]).
    pub fn start(addr: SocketAddr, settings: SimSettings) -> io::Result<SimController> {
        let (max_tcp, frame_timeout, idle_timeout) = (
            settings.max_tcp_clients,
            settings.frame_timeout,
            settings.idle_timeout,
        );
        let controller = Controller::new(settings)
            .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e.to_string()))?;
        let listener = TcpListener::bind(addr)?;
        let tcp_addr = listener.local_addr()?;
        let udp = UdpSocket::bind(tcp_addr).or_else(|_| UdpSocket::bind(addr))?;
        let udp_addr = udp.local_addr()?;
        let shared = Arc::new(Shared {
            controller: Mutex::new(controller),
            epoch: Instant::now(),
            stop: AtomicBool::new(false),
            frozen: AtomicBool::new(false),
            next_conn: AtomicU64::new(0),
            tcp_streams: Mutex::new(HashMap::new()),
            tcp_threads: Mutex::new(Vec::new()),
            tcp_active: AtomicUsize::new(0),
            tcp_connections: AtomicU64::new(0),
            tcp_closed: AtomicU64::new(0),
            malformed: AtomicU64::new(0),
            timed_out: AtomicU64::new(0),
            max_tcp,
            frame_timeout,
            idle_timeout,
        });
        let tcp_shared = Arc::clone(&shared);
        let udp_shared = Arc::clone(&shared);
        let threads = vec![
            thread::Builder::new()
                .name("bcap-sim-accept".into())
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

    /// A snapshot of the robot and counters, the controller brought up to now.
    pub fn status(&self) -> SimStatus {
        let now = self.shared.now();
        let mut status = lock(&self.shared.controller).status(now);
        let s = &self.shared;
        status.tcp_connections = s.tcp_connections.load(Ordering::SeqCst);
        status.tcp_connections_closed = s.tcp_closed.load(Ordering::SeqCst);
        status.malformed_frames = s.malformed.load(Ordering::SeqCst);
        status.timed_out_connections = s.timed_out.load(Ordering::SeqCst);
        status
    }

    /// TCP clients being served now.
    pub fn tcp_clients(&self) -> usize {
        self.shared.tcp_active.load(Ordering::SeqCst)
    }

    /// `true`: stop answering (requests are read and dropped unexecuted);
    /// `false`: answer again. The controller clock keeps running, so a
    /// slave mode left without targets meanwhile raises the late-command
    /// error.
    pub fn set_frozen(&self, frozen: bool) {
        self.shared.frozen.store(frozen, Ordering::SeqCst);
    }

    /// Stops serving, closes every open connection and joins every thread.
    pub fn shutdown(mut self) {
        self.stop_and_join();
    }

    fn stop_and_join(&mut self) {
        if self.threads.is_empty() {
            return;
        }
        self.shared.stop.store(true, Ordering::SeqCst);
        for stream in lock(&self.shared.tcp_streams).values() {
            let _ = stream.shutdown(Shutdown::Both);
        }
        let _ = TcpStream::connect_timeout(&wake_addr(self.tcp_addr), Duration::from_secs(1));
        if let Ok(socket) = UdpSocket::bind(unspecified(self.udp_addr)) {
            let _ = socket.send_to(&[], wake_addr(self.udp_addr));
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        // The accept thread is gone: no new connection threads appear.
        for stream in lock(&self.shared.tcp_streams).values() {
            let _ = stream.shutdown(Shutdown::Both);
        }
        let handles: Vec<_> = lock(&self.shared.tcp_threads).drain(..).collect();
        for t in handles {
            let _ = t.join();
        }
    }
}

impl Drop for SimController {
    fn drop(&mut self) {
        self.stop_and_join();
    }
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

/// A reply with no value.
fn bare(serial: u16, hresult: Hresult) -> Reply {
    Reply {
        serial,
        reserved: 0,
        hresult,
        args: Vec::new(),
    }
}

fn encode(reply: &Reply) -> Vec<u8> {
    let mut buf = Vec::with_capacity(128);
    if codec::encode_reply(reply, &mut buf).is_err() {
        buf.clear();
        let _ = codec::encode_reply(&bare(reply.serial, Hresult::E_UNEXPECTED), &mut buf);
    }
    buf
}

/// The serial of a frame whose header is readable (SOH and 7 bytes).
fn serial_of(bytes: &[u8]) -> Option<u16> {
    (bytes.len() >= 7 && bytes[0] == codec::SOH).then(|| u16::from_le_bytes([bytes[5], bytes[6]]))
}

// -------------------------------------------------------------- TCP

fn tcp_loop(shared: &Arc<Shared>, listener: &TcpListener) {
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
        if shared.tcp_active.load(Ordering::SeqCst) >= shared.max_tcp {
            let _ = stream.shutdown(Shutdown::Both);
            continue; // over the client limit: closed at once
        }
        let conn = shared.new_conn();
        let Ok(clone) = stream.try_clone() else {
            continue;
        };
        shared.tcp_connections.fetch_add(1, Ordering::SeqCst);
        shared.tcp_active.fetch_add(1, Ordering::SeqCst);
        lock(&shared.tcp_streams).insert(conn.0, clone);
        lock(&shared.controller).connect(conn);
        let s = Arc::clone(shared);
        let spawned = thread::Builder::new()
            .name(format!("bcap-sim-tcp-{}", conn.0))
            .spawn(move || {
                if !s.stopping() {
                    serve_tcp(&s, stream, conn);
                }
                lock(&s.tcp_streams).remove(&conn.0);
                let now = s.now();
                lock(&s.controller).disconnect(conn, now);
                s.tcp_active.fetch_sub(1, Ordering::SeqCst);
                s.tcp_closed.fetch_add(1, Ordering::SeqCst);
            });
        match spawned {
            Ok(handle) => {
                let mut threads = lock(&shared.tcp_threads);
                threads.retain(|t| !t.is_finished());
                threads.push(handle);
            }
            Err(_) => {
                lock(&shared.tcp_streams).remove(&conn.0);
                lock(&shared.controller).disconnect(conn, shared.now());
                shared.tcp_active.fetch_sub(1, Ordering::SeqCst);
                shared.tcp_closed.fetch_add(1, Ordering::SeqCst);
            }
        }
    }
}

/// Serves one TCP client until it closes, times out, breaks the framing,
/// or the simulator stops.
fn serve_tcp(shared: &Shared, mut stream: TcpStream, conn: ConnId) {
    let _ = stream.set_nodelay(true);
    let _ = stream.set_write_timeout(Some(Duration::from_secs(2)));
    let mut rx: Vec<u8> = Vec::with_capacity(1024);
    let mut chunk = [0u8; 4096];
    let mut frame_started: Option<Instant> = None;
    let mut last_activity = Instant::now();
    loop {
        // Answer every whole frame buffered.
        loop {
            match codec::decode_request(&rx) {
                Ok(Decoded::Complete { message, consumed }) => {
                    rx.drain(..consumed);
                    if shared.frozen() {
                        continue; // read and dropped, never executed
                    }
                    if !respond_tcp(shared, &stream, conn, &message) {
                        return;
                    }
                }
                Ok(Decoded::Incomplete { .. }) => break,
                Err(e) => {
                    shared.malformed.fetch_add(1, Ordering::SeqCst);
                    // A sound envelope: skip the frame and answer it.
                    let Ok(Some(len)) = codec::frame_len(&rx) else {
                        return; // out of step: drop the connection
                    };
                    let serial = serial_of(&rx).unwrap_or(0);
                    rx.drain(..len);
                    let code = match e {
                        DecodeError::UnknownFunction { .. } => Hresult::E_INVALIDARG,
                        _ => Hresult::E_INVALIDPACKET,
                    };
                    if !shared.frozen() && stream.write_all(&encode(&bare(serial, code))).is_err() {
                        return;
                    }
                }
            }
        }
        let now = Instant::now();
        frame_started = if rx.is_empty() {
            None
        } else {
            frame_started.or(Some(now))
        };
        let left = match frame_started {
            Some(t0) => shared.frame_timeout.saturating_sub(now - t0),
            None => shared.idle_timeout.saturating_sub(now - last_activity),
        };
        if left.is_zero() {
            shared.timed_out.fetch_add(1, Ordering::SeqCst);
            return;
        }
        let read = stream
            .set_read_timeout(Some(left))
            .and_then(|()| stream.read(&mut chunk));
        match read {
            Ok(0) => return,
            Ok(n) => {
                rx.extend_from_slice(&chunk[..n]);
                last_activity = Instant::now();
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock
                        | io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                ) => {}
            Err(_) => return,
        }
        if shared.stopping() {
            return;
        }
    }
}

/// Executes one request and writes its reply (after its release time,
/// with heartbeats meanwhile). `false` if the connection broke.
fn respond_tcp(shared: &Shared, stream: &TcpStream, conn: ConnId, req: &Request) -> bool {
    let response = shared.handle(conn, req);
    let release = shared.epoch + response.release_at;
    let mut out = stream;
    loop {
        let left = release.saturating_duration_since(Instant::now());
        if left.is_zero() || shared.stopping() {
            break;
        }
        match response.heartbeat {
            Some(period) if period < left => {
                thread::sleep(period);
                let beat = encode(&bare(req.serial, Hresult::S_EXECUTING));
                if out.write_all(&beat).is_err() {
                    return false;
                }
            }
            _ => thread::sleep(left),
        }
    }
    out.write_all(&encode(&response.reply)).is_ok()
}

// -------------------------------------------------------------- UDP

/// UDP state per peer: its connection id and the cached last reply.
struct Peer {
    conn: ConnId,
    /// Effective `reserved` (first-transmission serial) of the cached request.
    cached_key: Option<u16>,
    cached_reply: Vec<u8>,
    /// Key of a request whose reply is being held.
    pending_key: Option<u16>,
    last_seen: Instant,
}

/// A held reply (0x202 or a slow call), with its heartbeats.
struct Pending {
    to: SocketAddr,
    key: u16,
    serial: u16,
    release: Instant,
    heartbeat: Option<(Duration, Instant)>,
    bytes: Vec<u8>,
    /// Service_Stop: forget the peer once sent.
    forget: bool,
}

impl Pending {
    fn next_event(&self) -> Instant {
        self.heartbeat
            .map_or(self.release, |(_, at)| at.min(self.release))
    }
}

fn udp_loop(shared: &Shared, socket: &UdpSocket) {
    let mut peers: HashMap<SocketAddr, Peer> = HashMap::new();
    let mut pending: Vec<Pending> = Vec::new();
    let mut buf = [0u8; 2048];
    while !shared.stopping() {
        fire_due(shared, socket, &mut peers, &mut pending);
        let now = Instant::now();
        let wait = pending
            .iter()
            .map(|p| p.next_event().saturating_duration_since(now))
            .min()
            .unwrap_or(Duration::from_millis(500))
            .clamp(Duration::from_micros(100), Duration::from_millis(500));
        let _ = socket.set_read_timeout(Some(wait));
        let Ok((n, from)) = socket.recv_from(&mut buf) else {
            continue; // timeout, or ICMP port-unreachable from a vanished peer
        };
        if shared.stopping() {
            return;
        }
        serve_datagram(shared, socket, &mut peers, &mut pending, &buf[..n], from);
    }
}

/// Sends the held replies and heartbeats that are due.
fn fire_due(
    shared: &Shared,
    socket: &UdpSocket,
    peers: &mut HashMap<SocketAddr, Peer>,
    pending: &mut Vec<Pending>,
) {
    let now = Instant::now();
    let mut i = 0;
    while i < pending.len() {
        let p = &mut pending[i];
        if p.release <= now {
            let p = pending.swap_remove(i);
            let _ = socket.send_to(&p.bytes, p.to);
            finish_udp(shared, peers, p.to, p.key, p.bytes, p.forget);
            continue;
        }
        if let Some((period, at)) = p.heartbeat {
            if at <= now {
                let _ = socket.send_to(&encode(&bare(p.serial, Hresult::S_EXECUTING)), p.to);
                p.heartbeat = Some((period, now + period));
            }
        }
        i += 1;
    }
}

/// A reply has gone out: cache it (or forget the peer after Service_Stop).
fn finish_udp(
    shared: &Shared,
    peers: &mut HashMap<SocketAddr, Peer>,
    to: SocketAddr,
    key: u16,
    bytes: Vec<u8>,
    forget: bool,
) {
    if forget {
        if let Some(peer) = peers.remove(&to) {
            lock(&shared.controller).disconnect(peer.conn, shared.now());
        }
        return;
    }
    if let Some(peer) = peers.get_mut(&to) {
        // A newer request may be held meanwhile: keep its mark.
        if peer.pending_key == Some(key) {
            peer.pending_key = None;
        }
        peer.cached_key = Some(key);
        peer.cached_reply = bytes;
    }
}

fn serve_datagram(
    shared: &Shared,
    socket: &UdpSocket,
    peers: &mut HashMap<SocketAddr, Peer>,
    pending: &mut Vec<Pending>,
    datagram: &[u8],
    from: SocketAddr,
) {
    if datagram.is_empty() {
        return; // a wake-up
    }
    if datagram.len() > MAX_UDP_FRAME_LEN {
        shared.malformed.fetch_add(1, Ordering::SeqCst);
        return; // Denso drops oversized datagrams
    }
    if shared.frozen() {
        return;
    }
    let request = match codec::decode_request(datagram) {
        Ok(Decoded::Complete { message, consumed }) if consumed == datagram.len() => message,
        other => {
            shared.malformed.fetch_add(1, Ordering::SeqCst);
            let code = match other {
                Err(DecodeError::UnknownFunction { .. }) => Hresult::E_INVALIDARG,
                _ => Hresult::E_INVALIDPACKET,
            };
            if let Some(serial) = serial_of(datagram) {
                let _ = socket.send_to(&encode(&bare(serial, code)), from);
            }
            return;
        }
    };
    let now = Instant::now();
    if !peers.contains_key(&from) && peers.len() >= MAX_UDP_PEERS {
        let idle: Vec<SocketAddr> = peers
            .iter()
            .filter(|(_, p)| now - p.last_seen > UDP_PEER_IDLE && p.pending_key.is_none())
            .map(|(a, _)| *a)
            .collect();
        if let Some(peer) = idle.first().and_then(|addr| peers.remove(addr)) {
            lock(&shared.controller).disconnect(peer.conn, shared.now());
        }
    }
    if !peers.contains_key(&from) && peers.len() >= MAX_UDP_PEERS {
        let bytes = encode(&bare(request.serial, Hresult::E_MAX_CONNECT));
        let _ = socket.send_to(&bytes, from);
        return;
    }
    let peer = peers.entry(from).or_insert_with(|| {
        let conn = shared.new_conn();
        lock(&shared.controller).connect(conn);
        Peer {
            conn,
            cached_key: None,
            cached_reply: Vec::new(),
            pending_key: None,
            last_seen: now,
        }
    });
    peer.last_seen = now;
    let key = if request.reserved == 0 {
        request.serial
    } else {
        request.reserved
    };
    if peer.pending_key == Some(key) {
        return; // a retransmission of a request still being held
    }
    if peer.cached_key == Some(key) && peer.cached_reply.len() >= codec::MIN_FRAME_LEN {
        peer.cached_reply[5..7].copy_from_slice(&request.serial.to_le_bytes());
        let _ = socket.send_to(&peer.cached_reply, from);
        return;
    }
    let response = shared.handle(peer.conn, &request);
    let mut bytes = encode(&response.reply);
    if bytes.len() > MAX_UDP_FRAME_LEN {
        bytes = encode(&bare(request.serial, Hresult::E_TOO_MUCH_DATA));
    }
    let forget = request.func == super::message::FuncId::ServiceStop;
    let release = shared.epoch + response.release_at;
    if release <= Instant::now() {
        let _ = socket.send_to(&bytes, from);
        finish_udp(shared, peers, from, key, bytes, forget);
        return;
    }
    peer.pending_key = Some(key);
    pending.push(Pending {
        to: from,
        key,
        serial: request.serial,
        release,
        heartbeat: response.heartbeat.map(|p| (p, Instant::now() + p)),
        bytes,
        forget,
    });
}

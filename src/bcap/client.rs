//! Blocking b-CAP client over TCP or UDP.
//!
//! One request is in flight at a time. Each transmission gets a fresh serial
//! (1..=65535, wrapping to 1, never 0), as Denso's C client does.
//!
//! Replies (protocol reference, sections 4, 7, 8):
//! - a reply whose serial matches is the answer, except `S_EXECUTING`
//!   heartbeats, which are dropped and restart the receive timeout (bounded
//!   by [`ClientSettings::max_call_duration`]);
//! - a reply to one of the last [`STALE_SERIAL_WINDOW`] serials this client
//!   sent is a late answer to a timed-out call and is dropped;
//! - any other serial is [`LinkError::UnexpectedSerial`].
//!
//! On UDP the `reserved` field carries the serial of the first transmission;
//! on a receive timeout the same body is resent with a new serial and the
//! same `reserved`, up to [`ClientSettings::udp_attempts`] transmissions in
//! all. The socket is connected, so only the server's address and port are
//! heard.
//!
//! On TCP a malformed frame, a peer close, a send failure or a timeout in
//! the middle of a frame closes the client (the byte stream is out of step);
//! a timeout between frames, a wrong serial or a controller error leave it
//! usable. On UDP only a send failure is fatal.

use std::io::{self, Read, Write};
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, TcpStream, UdpSocket};
use std::time::{Duration, Instant};

use super::codec::{self, Decoded, MAX_UDP_FRAME_LEN};
use super::error::{BcapError, LinkError, Operation};
use super::message::{FuncId, Hresult, Reply};
use super::variant::Variant;

/// How many recently used serials count as "late reply, drop it".
pub const STALE_SERIAL_WINDOW: u16 = 1024;

/// Largest datagram read from the socket; anything above
/// [`MAX_UDP_FRAME_LEN`] is reported, not decoded \[bytes\].
const UDP_RECV_BUF: usize = 2048;

/// Timeouts and retry policy of a [`Client`].
#[derive(Debug, Clone, PartialEq)]
pub struct ClientSettings {
    /// TCP connection timeout. Default 3 s (the ROS driver's 3000 ms).
    pub connect_timeout: Duration,
    /// Timeout for writing one request. Default 3 s.
    pub send_timeout: Duration,
    /// Timeout for a reply to one transmission; restarted by every
    /// `S_EXECUTING` heartbeat. Default 3 s.
    pub receive_timeout: Duration,
    /// UDP transmissions per call, first try included, 1..=7 (Denso clamps
    /// to this range). Ignored on TCP, which sends once. Default 5 (ROS).
    pub udp_attempts: u8,
    /// Longest a call may be kept alive by heartbeats. Default 180 s (the
    /// server's default `InvokeTimeout`).
    pub max_call_duration: Duration,
}

impl Default for ClientSettings {
    fn default() -> Self {
        ClientSettings {
            connect_timeout: Duration::from_secs(3),
            send_timeout: Duration::from_secs(3),
            receive_timeout: Duration::from_secs(3),
            udp_attempts: 5,
            max_call_duration: Duration::from_secs(180),
        }
    }
}

impl ClientSettings {
    /// Checks that every timeout is non-zero and `udp_attempts` is in 1..=7.
    pub fn validate(&self) -> Result<(), BcapError> {
        let invalid = |reason| Err(BcapError::InvalidSettings { reason });
        if self.connect_timeout.is_zero()
            || self.send_timeout.is_zero()
            || self.receive_timeout.is_zero()
            || self.max_call_duration.is_zero()
        {
            return invalid("timeouts must be greater than zero");
        }
        if !(1..=7).contains(&self.udp_attempts) {
            return invalid("udp_attempts must be in 1..=7");
        }
        Ok(())
    }
}

/// Which transport a [`Client`] speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transport {
    /// One TCP connection; `reserved` = 0; no retries.
    Tcp,
    /// Connected UDP socket; one frame per datagram (≤ 503 bytes); retries.
    Udp,
}

/// A controller object handle, as returned by Controller_Connect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ControllerHandle(pub i32);

/// A variable object handle, as returned by Controller_GetVariable or
/// Robot_GetVariable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct VariableHandle(pub i32);

/// The provider name Denso's samples and the ROS driver pass to
/// Controller_Connect for an RC8 (`"CaoProv.DENSO.VRC9"` for an RC9).
/// `"CaoProv.DENSO.RC8"` is what PC-side ORiN uses; no Denso b-CAP code
/// sends it to a controller (protocol reference, section 6.1).
pub const DEFAULT_PROVIDER: &str = "CaoProv.DENSO.VRC";

/// The names [`Client::open`] sends.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ControllerSettings {
    /// Service_Start option. Default `",WDT=400,InvokeTimeout=180000"`
    /// (the ROS driver's: 400 ms heartbeats).
    pub service_option: String,
    /// Controller name. Default `""` (ROS leaves it empty).
    pub name: String,
    /// Provider. Default [`DEFAULT_PROVIDER`], `"CaoProv.DENSO.VRC"`.
    pub provider: String,
    /// Machine. Default `"localhost"` (the controller itself).
    pub machine: String,
    /// Robot name for Controller_GetRobot. Default `"Arm"` (Denso's samples).
    pub robot: String,
}

impl Default for ControllerSettings {
    fn default() -> Self {
        ControllerSettings {
            service_option: ",WDT=400,InvokeTimeout=180000".into(),
            name: String::new(),
            provider: DEFAULT_PROVIDER.into(),
            machine: "localhost".into(),
            robot: "Arm".into(),
        }
    }
}

/// A robot object handle, as returned by Controller_GetRobot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RobotHandle(pub i32);

enum Link {
    Tcp(TcpStream),
    Udp(UdpSocket),
    Closed,
}

/// A blocking b-CAP client. See the module docs for the reply rules.
pub struct Client {
    link: Link,
    transport: Transport,
    peer: SocketAddr,
    settings: ClientSettings,
    /// No call runs past this instant (transmissions, retries, heartbeats).
    deadline: Option<Instant>,
    last_serial: u16,
    serials_issued: u64,
    tx: Vec<u8>,
    rx: Vec<u8>,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client")
            .field("transport", &self.transport)
            .field("peer", &self.peer)
            .field("connected", &self.is_connected())
            .field("last_serial", &self.last_serial)
            .finish()
    }
}

fn io_error(op: Operation, e: &io::Error, after: Duration) -> LinkError {
    match e.kind() {
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut => LinkError::Timeout { op, after },
        kind => LinkError::Io { op, kind },
    }
}

impl Client {
    /// Opens a TCP connection to a b-CAP server (port 5007 by default on a controller).
    pub fn connect_tcp(addr: SocketAddr, settings: ClientSettings) -> Result<Client, BcapError> {
        settings.validate()?;
        let op = Operation::Connect;
        let stream = TcpStream::connect_timeout(&addr, settings.connect_timeout)
            .map_err(|e| io_error(op, &e, settings.connect_timeout))?;
        let setup = |e: io::Error| LinkError::Io { op, kind: e.kind() };
        stream.set_nodelay(true).map_err(setup)?;
        stream
            .set_write_timeout(Some(settings.send_timeout))
            .map_err(setup)?;
        Ok(Client::new(
            Link::Tcp(stream),
            Transport::Tcp,
            addr,
            settings,
        ))
    }

    /// Binds an ephemeral UDP socket and connects it to a b-CAP server.
    pub fn connect_udp(addr: SocketAddr, settings: ClientSettings) -> Result<Client, BcapError> {
        settings.validate()?;
        let op = Operation::Connect;
        let setup = |e: io::Error| LinkError::Io { op, kind: e.kind() };
        let local: SocketAddr = match addr {
            SocketAddr::V4(_) => (Ipv4Addr::UNSPECIFIED, 0).into(),
            SocketAddr::V6(_) => (Ipv6Addr::UNSPECIFIED, 0).into(),
        };
        let socket = UdpSocket::bind(local).map_err(setup)?;
        socket.connect(addr).map_err(setup)?;
        socket
            .set_write_timeout(Some(settings.send_timeout))
            .map_err(setup)?;
        Ok(Client::new(
            Link::Udp(socket),
            Transport::Udp,
            addr,
            settings,
        ))
    }

    fn new(link: Link, transport: Transport, peer: SocketAddr, settings: ClientSettings) -> Client {
        Client {
            link,
            transport,
            peer,
            settings,
            deadline: None,
            last_serial: 0,
            serials_issued: 0,
            tx: Vec::with_capacity(256),
            rx: Vec::with_capacity(UDP_RECV_BUF),
        }
    }

    /// The transport in use.
    pub fn transport(&self) -> Transport {
        self.transport
    }

    /// The server's address.
    pub fn peer_addr(&self) -> SocketAddr {
        self.peer
    }

    /// False once the client was closed by the peer, a fatal error or [`Client::close`].
    pub fn is_connected(&self) -> bool {
        !matches!(self.link, Link::Closed)
    }

    /// The settings in force.
    pub fn settings(&self) -> &ClientSettings {
        &self.settings
    }

    /// Replaces the settings (e.g. the short slave-mode timeouts); the send
    /// timeout applies from the next call.
    pub fn set_settings(&mut self, settings: ClientSettings) -> Result<(), BcapError> {
        settings.validate()?;
        let timeout = Some(settings.send_timeout);
        let result = match &self.link {
            Link::Tcp(s) => s.set_write_timeout(timeout),
            Link::Udp(s) => s.set_write_timeout(timeout),
            Link::Closed => Ok(()),
        };
        result.map_err(|e| LinkError::Io {
            op: Operation::Send,
            kind: e.kind(),
        })?;
        self.settings = settings;
        Ok(())
    }

    /// Sets (or clears) an absolute deadline that bounds every later call:
    /// each transmission waits at most until then, UDP retries stop there,
    /// and heartbeats cannot keep a call alive past it. A call cut short
    /// fails with [`LinkError::Timeout`] (`after` = the time it waited).
    /// [`SlaveSession`](super::SlaveSession) uses it to bound its clean-up.
    pub fn set_call_deadline(&mut self, deadline: Option<Instant>) {
        self.deadline = deadline;
    }

    /// The deadline set by [`Client::set_call_deadline`], if any.
    pub fn call_deadline(&self) -> Option<Instant> {
        self.deadline
    }

    /// The serial of the last transmission (0 before the first).
    pub fn last_serial(&self) -> u16 {
        self.last_serial
    }

    /// Drops the connection. Later calls fail with [`LinkError::NotConnected`].
    pub fn close(&mut self) {
        if let Link::Tcp(s) = &self.link {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
        self.link = Link::Closed;
        self.rx.clear();
    }

    // ------------------------------------------------------------ typed calls

    /// Service_Start with an option string such as `",WDT=400,InvokeTimeout=180000"`.
    pub fn service_start(&mut self, option: &str) -> Result<(), BcapError> {
        self.call(FuncId::ServiceStart, &[Variant::Bstr(option.into())])
            .map(drop)
    }

    /// Service_Stop.
    pub fn service_stop(&mut self) -> Result<(), BcapError> {
        self.call(FuncId::ServiceStop, &[]).map(drop)
    }

    /// Controller_Connect(name, provider, machine, option), e.g.
    /// `("", "CaoProv.DENSO.VRC", "localhost", "")` for an RC8.
    pub fn controller_connect(
        &mut self,
        name: &str,
        provider: &str,
        machine: &str,
        option: &str,
    ) -> Result<ControllerHandle, BcapError> {
        let args = [name, provider, machine, option].map(|s| Variant::Bstr(s.into()));
        let reply = self.call(FuncId::ControllerConnect, &args)?;
        handle_of(FuncId::ControllerConnect, &reply).map(ControllerHandle)
    }

    /// Controller_Disconnect.
    pub fn controller_disconnect(&mut self, controller: ControllerHandle) -> Result<(), BcapError> {
        self.call(FuncId::ControllerDisconnect, &[Variant::I4(controller.0)])
            .map(drop)
    }

    /// Controller_GetRobot(controller, name, option); Denso's samples use name `"Arm"`.
    pub fn controller_get_robot(
        &mut self,
        controller: ControllerHandle,
        name: &str,
        option: &str,
    ) -> Result<RobotHandle, BcapError> {
        let args = [
            Variant::I4(controller.0),
            Variant::Bstr(name.into()),
            Variant::Bstr(option.into()),
        ];
        let reply = self.call(FuncId::ControllerGetRobot, &args)?;
        handle_of(FuncId::ControllerGetRobot, &reply).map(RobotHandle)
    }

    /// Robot_Execute(robot, command, param). Returns the value, or
    /// [`Variant::Empty`] when the reply carries none.
    pub fn robot_execute(
        &mut self,
        robot: RobotHandle,
        command: &str,
        param: Variant,
    ) -> Result<Variant, BcapError> {
        let args = [Variant::I4(robot.0), Variant::Bstr(command.into()), param];
        let mut reply = self.call(FuncId::RobotExecute, &args)?;
        Ok(reply.args.pop().unwrap_or(Variant::Empty))
    }

    /// Controller_Execute(controller, command, param), e.g. `"ClearError"`
    /// with [`Variant::Empty`]. Returns the value, or [`Variant::Empty`].
    pub fn controller_execute(
        &mut self,
        controller: ControllerHandle,
        command: &str,
        param: Variant,
    ) -> Result<Variant, BcapError> {
        let args = [
            Variant::I4(controller.0),
            Variant::Bstr(command.into()),
            param,
        ];
        let mut reply = self.call(FuncId::ControllerExecute, &args)?;
        Ok(reply.args.pop().unwrap_or(Variant::Empty))
    }

    /// Controller_GetVariable(controller, name, ""), e.g. `"@ERROR_CODE"`.
    pub fn controller_get_variable(
        &mut self,
        controller: ControllerHandle,
        name: &str,
    ) -> Result<VariableHandle, BcapError> {
        let args = [
            Variant::I4(controller.0),
            Variant::Bstr(name.into()),
            Variant::Bstr(String::new()),
        ];
        let reply = self.call(FuncId::ControllerGetVariable, &args)?;
        handle_of(FuncId::ControllerGetVariable, &reply).map(VariableHandle)
    }

    /// Robot_GetVariable(robot, name, ""), e.g. `"@CURRENT_ANGLE"`.
    pub fn robot_get_variable(
        &mut self,
        robot: RobotHandle,
        name: &str,
    ) -> Result<VariableHandle, BcapError> {
        let args = [
            Variant::I4(robot.0),
            Variant::Bstr(name.into()),
            Variant::Bstr(String::new()),
        ];
        let reply = self.call(FuncId::RobotGetVariable, &args)?;
        handle_of(FuncId::RobotGetVariable, &reply).map(VariableHandle)
    }

    /// Variable_GetValue.
    pub fn variable_get_value(&mut self, variable: VariableHandle) -> Result<Variant, BcapError> {
        let mut reply = self.call(FuncId::VariableGetValue, &[Variant::I4(variable.0)])?;
        Ok(reply.args.pop().unwrap_or(Variant::Empty))
    }

    /// Variable_PutValue.
    pub fn variable_put_value(
        &mut self,
        variable: VariableHandle,
        value: Variant,
    ) -> Result<(), BcapError> {
        self.call(FuncId::VariablePutValue, &[Variant::I4(variable.0), value])
            .map(drop)
    }

    /// Variable_Release.
    pub fn variable_release(&mut self, variable: VariableHandle) -> Result<(), BcapError> {
        self.call(FuncId::VariableRelease, &[Variant::I4(variable.0)])
            .map(drop)
    }

    /// Service_Start, Controller_Connect and Controller_GetRobot with the
    /// names of `settings`: the usual opening of a controller connection.
    pub fn open(
        &mut self,
        settings: &ControllerSettings,
    ) -> Result<(ControllerHandle, RobotHandle), BcapError> {
        self.service_start(&settings.service_option)?;
        let ctrl =
            self.controller_connect(&settings.name, &settings.provider, &settings.machine, "")?;
        let robot = self.controller_get_robot(ctrl, &settings.robot, "")?;
        Ok((ctrl, robot))
    }

    /// Robot_Release, Controller_Disconnect and Service_Stop, all tried;
    /// reports the first failure.
    pub fn close_objects(
        &mut self,
        controller: ControllerHandle,
        robot: RobotHandle,
    ) -> Result<(), BcapError> {
        let a = self.robot_release(robot);
        let b = self.controller_disconnect(controller);
        let c = self.service_stop();
        a.and(b).and(c)
    }

    /// Robot_Release.
    pub fn robot_release(&mut self, robot: RobotHandle) -> Result<(), BcapError> {
        self.call(FuncId::RobotRelease, &[Variant::I4(robot.0)])
            .map(drop)
    }

    /// Calls any function. A failure HRESULT becomes
    /// [`BcapError::Controller`]; success codes other than `S_OK` (e.g.
    /// `S_BUF_FULL`) are returned in the [`Reply`].
    pub fn call(&mut self, func: FuncId, args: &[Variant]) -> Result<Reply, BcapError> {
        let mut reply = Reply {
            serial: 0,
            reserved: 0,
            hresult: Hresult::S_OK,
            args: Vec::new(),
        };
        self.call_into(func, args, &mut reply)?;
        Ok(reply)
    }

    /// [`Client::call`] decoding into `reply`, whose buffers are reused
    /// ([`codec::decode_reply_into`]): once `reply` has held an answer of
    /// the same shape, and the receive buffer has grown to the frame size,
    /// a call allocates nothing. On a controller error `reply` holds the
    /// failing reply (e.g. the `VT_EMPTY` value of a refused slvMove).
    pub fn call_into(
        &mut self,
        func: FuncId,
        args: &[Variant],
        reply: &mut Reply,
    ) -> Result<(), BcapError> {
        match self.transport {
            Transport::Tcp => self.call_tcp(func, args, reply)?,
            Transport::Udp => self.call_udp(func, args, reply)?,
        }
        if reply.hresult.is_failure() {
            return Err(BcapError::Controller {
                func,
                hresult: reply.hresult,
            });
        }
        Ok(())
    }

    // ------------------------------------------------------------ serials

    fn next_serial(&mut self) -> u16 {
        self.last_serial = if self.last_serial == u16::MAX {
            1
        } else {
            self.last_serial + 1
        };
        self.serials_issued += 1;
        self.last_serial
    }

    /// True if `received` is one of the recent serials sent before `expected`.
    fn is_stale(&self, expected: u16, received: u16) -> bool {
        if received == 0 {
            return false;
        }
        let distance = expected.wrapping_sub(received);
        let sent_before = self.serials_issued.saturating_sub(1);
        distance != 0 && u64::from(distance) <= sent_before.min(u64::from(STALE_SERIAL_WINDOW))
    }

    /// Classifies a decoded reply for the request with `serial`: `true` if
    /// it answers it, `false` if it is a stale one to drop.
    fn classify(&self, serial: u16, reply: &Reply) -> Result<bool, LinkError> {
        if reply.serial == serial {
            return Ok(true);
        }
        if self.is_stale(serial, reply.serial) {
            return Ok(false);
        }
        Err(LinkError::UnexpectedSerial {
            expected: serial,
            received: reply.serial,
        })
    }

    // ------------------------------------------------------------ TCP

    fn call_tcp(
        &mut self,
        func: FuncId,
        args: &[Variant],
        reply: &mut Reply,
    ) -> Result<(), LinkError> {
        if !self.is_connected() {
            return Err(LinkError::NotConnected);
        }
        let mut timer = ReplyTimer::start(&self.settings, self.deadline)?;
        let serial = self.next_serial();
        self.tx.clear();
        codec::encode_request_parts(serial, 0, func, args, &mut self.tx)?;
        self.send_tcp()?;
        loop {
            self.read_tcp_frame(timer.deadline, reply)
                .map_err(|e| timer.explain(e))?;
            if self.classify(serial, reply)? {
                if reply.hresult != Hresult::S_EXECUTING {
                    return Ok(());
                }
                timer.heartbeat()?;
            }
        }
    }

    fn send_tcp(&mut self) -> Result<(), LinkError> {
        let Link::Tcp(stream) = &mut self.link else {
            return Err(LinkError::NotConnected);
        };
        let result = stream.write_all(&self.tx);
        if let Err(e) = result {
            let err = io_error(Operation::Send, &e, self.settings.send_timeout);
            self.close();
            return Err(err);
        }
        Ok(())
    }

    /// Reads until one whole frame is buffered and decodes it.
    fn read_tcp_frame(&mut self, deadline: Instant, reply: &mut Reply) -> Result<(), LinkError> {
        let mut chunk = [0u8; 4096];
        loop {
            match codec::decode_reply_into(&self.rx, reply) {
                Ok(Decoded::Complete { consumed, .. }) => {
                    self.rx.drain(..consumed);
                    return Ok(());
                }
                Ok(Decoded::Incomplete { .. }) => {}
                Err(e) => {
                    self.close();
                    return Err(LinkError::Decode(e));
                }
            }
            let n = self.read_tcp_chunk(&mut chunk, deadline)?;
            self.rx.extend_from_slice(&chunk[..n]);
        }
    }

    fn read_tcp_chunk(&mut self, chunk: &mut [u8], deadline: Instant) -> Result<usize, LinkError> {
        let after = self.settings.receive_timeout;
        loop {
            let Link::Tcp(stream) = &mut self.link else {
                return Err(LinkError::NotConnected);
            };
            let Some(left) = deadline
                .checked_duration_since(Instant::now())
                .filter(|d| !d.is_zero())
            else {
                return Err(self.tcp_timeout(after));
            };
            let read = stream
                .set_read_timeout(Some(left))
                .and_then(|()| stream.read(chunk));
            match read {
                Ok(0) => {
                    let buffered = self.rx.len();
                    self.close();
                    return Err(LinkError::Closed { buffered });
                }
                Ok(n) => return Ok(n),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => {
                    let err = io_error(Operation::Receive, &e, after);
                    if matches!(err, LinkError::Timeout { .. }) {
                        return Err(self.tcp_timeout(after));
                    }
                    self.close();
                    return Err(err);
                }
            }
        }
    }

    /// A timeout between frames leaves the stream in step; in the middle of
    /// a frame it does not, so the client closes.
    fn tcp_timeout(&mut self, after: Duration) -> LinkError {
        if !self.rx.is_empty() {
            let buffered = self.rx.len();
            let needed = match codec::decode_reply(&self.rx) {
                Ok(Decoded::Incomplete { needed }) => needed,
                _ => 0,
            };
            self.close();
            return LinkError::TruncatedFrame { buffered, needed };
        }
        LinkError::Timeout {
            op: Operation::Receive,
            after,
        }
    }

    // ------------------------------------------------------------ UDP

    fn call_udp(
        &mut self,
        func: FuncId,
        args: &[Variant],
        reply: &mut Reply,
    ) -> Result<(), LinkError> {
        if !self.is_connected() {
            return Err(LinkError::NotConnected);
        }
        let started = Instant::now();
        // Refuse at once when the deadline has passed.
        ReplyTimer::start(&self.settings, self.deadline)?;
        let first = self.next_serial();
        self.tx.clear();
        codec::encode_request_parts(first, first, func, args, &mut self.tx)?;
        if self.tx.len() > MAX_UDP_FRAME_LEN {
            return Err(LinkError::DatagramTooLong {
                len: self.tx.len(),
                max: MAX_UDP_FRAME_LEN,
            });
        }
        let mut serial = first;
        for attempt in 0..self.settings.udp_attempts {
            if attempt > 0 {
                if self.deadline.is_some_and(|d| Instant::now() >= d) {
                    break;
                }
                serial = self.next_serial();
                self.tx[5..7].copy_from_slice(&serial.to_le_bytes());
            }
            self.send_udp()?;
            match self.await_udp(serial, reply) {
                Err(LinkError::Timeout { .. }) => continue,
                other => return other,
            }
        }
        let after = match self.deadline {
            Some(_) => started.elapsed(),
            None => self.settings.receive_timeout * u32::from(self.settings.udp_attempts),
        };
        Err(LinkError::Timeout {
            op: Operation::Receive,
            after,
        })
    }

    fn send_udp(&mut self) -> Result<(), LinkError> {
        let Link::Udp(socket) = &self.link else {
            return Err(LinkError::NotConnected);
        };
        if let Err(e) = socket.send(&self.tx) {
            let err = io_error(Operation::Send, &e, self.settings.send_timeout);
            self.close();
            return Err(err);
        }
        Ok(())
    }

    /// Waits for the reply to one transmission.
    fn await_udp(&mut self, serial: u16, reply: &mut Reply) -> Result<(), LinkError> {
        let mut timer = ReplyTimer::start(&self.settings, self.deadline)?;
        loop {
            self.recv_udp_frame(timer.deadline, reply)
                .map_err(|e| timer.explain(e))?;
            if self.classify(serial, reply)? {
                if reply.hresult != Hresult::S_EXECUTING {
                    return Ok(());
                }
                timer.heartbeat()?;
            }
        }
    }

    fn recv_udp_frame(&mut self, deadline: Instant, reply: &mut Reply) -> Result<(), LinkError> {
        let after = self.settings.receive_timeout;
        let timeout = LinkError::Timeout {
            op: Operation::Receive,
            after,
        };
        let Link::Udp(socket) = &self.link else {
            return Err(LinkError::NotConnected);
        };
        let mut buf = [0u8; UDP_RECV_BUF];
        let n = loop {
            let Some(left) = deadline
                .checked_duration_since(Instant::now())
                .filter(|d| !d.is_zero())
            else {
                return Err(timeout);
            };
            let read = socket
                .set_read_timeout(Some(left))
                .and_then(|()| socket.recv(&mut buf));
            match read {
                Ok(n) => break n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(io_error(Operation::Receive, &e, after)),
            }
        };
        decode_datagram(&buf[..n], reply)
    }
}

/// Decodes a datagram that must hold exactly one frame into `reply`.
fn decode_datagram(datagram: &[u8], reply: &mut Reply) -> Result<(), LinkError> {
    let received = datagram.len();
    if received > MAX_UDP_FRAME_LEN {
        return Err(LinkError::DatagramTooLong {
            len: received,
            max: MAX_UDP_FRAME_LEN,
        });
    }
    match codec::decode_reply_into(datagram, reply)? {
        Decoded::Complete { consumed, .. } if consumed == received => Ok(()),
        Decoded::Complete { consumed, .. } => Err(LinkError::DatagramSize {
            received,
            declared: consumed,
        }),
        Decoded::Incomplete { needed } => Err(LinkError::DatagramSize {
            received,
            declared: received + needed,
        }),
    }
}

/// The receive deadline of one transmission, pushed back by heartbeats.
struct ReplyTimer {
    started: Instant,
    deadline: Instant,
    call_deadline: Instant,
    receive_timeout: Duration,
    max_call: Duration,
    /// The caller's hard deadline ([`Client::set_call_deadline`]).
    hard: Option<Instant>,
}

impl ReplyTimer {
    /// Fails at once if the hard deadline has already passed.
    fn start(settings: &ClientSettings, hard: Option<Instant>) -> Result<ReplyTimer, LinkError> {
        let now = Instant::now();
        if hard.is_some_and(|h| now >= h) {
            return Err(LinkError::Timeout {
                op: Operation::Send,
                after: Duration::ZERO,
            });
        }
        let cap = |t: Instant| hard.map_or(t, |h| t.min(h));
        Ok(ReplyTimer {
            started: now,
            deadline: cap(now + settings.receive_timeout),
            call_deadline: cap(now + settings.max_call_duration),
            receive_timeout: settings.receive_timeout,
            max_call: settings.max_call_duration,
            hard,
        })
    }

    /// A timeout whose receive deadline was the call's own (the
    /// heartbeat-extended call limit, or the caller's hard deadline)
    /// reports the time the call waited, not the receive timeout: after
    /// 180 s of `S_EXECUTING` heartbeats it says 180 s, not 3 s.
    fn explain(&self, e: LinkError) -> LinkError {
        match e {
            LinkError::Timeout { op, .. } if self.deadline >= self.call_deadline => {
                LinkError::Timeout {
                    op,
                    after: self.started.elapsed(),
                }
            }
            other => other,
        }
    }

    /// An `S_EXECUTING` arrived: restart the receive timeout, within the call limit.
    fn heartbeat(&mut self) -> Result<(), LinkError> {
        let now = Instant::now();
        if now >= self.call_deadline {
            let after = match self.hard {
                Some(h) if h <= self.call_deadline => self.started.elapsed(),
                _ => self.max_call,
            };
            return Err(LinkError::Timeout {
                op: Operation::Receive,
                after,
            });
        }
        self.deadline = (now + self.receive_timeout).min(self.call_deadline);
        Ok(())
    }
}

/// Extracts the VT_I4 handle a Connect/Get call returns.
fn handle_of(func: FuncId, reply: &Reply) -> Result<i32, BcapError> {
    reply
        .value()
        .and_then(Variant::as_i4)
        .ok_or(BcapError::UnexpectedReply {
            func,
            expected: "one VT_I4 handle",
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_settings_match_their_docs() {
        let s = ClientSettings::default();
        assert_eq!(s.connect_timeout, Duration::from_secs(3));
        assert_eq!(s.send_timeout, Duration::from_secs(3));
        assert_eq!(s.receive_timeout, Duration::from_secs(3));
        assert_eq!(s.udp_attempts, 5);
        assert_eq!(s.max_call_duration, Duration::from_secs(180));
        assert!(s.validate().is_ok());
    }

    #[test]
    fn controller_settings_defaults_match_their_docs() {
        let s = ControllerSettings::default();
        assert_eq!(s.provider, "CaoProv.DENSO.VRC");
        assert_eq!(s.provider, DEFAULT_PROVIDER);
        assert_eq!(s.service_option, ",WDT=400,InvokeTimeout=180000");
        assert_eq!((s.name.as_str(), s.machine.as_str()), ("", "localhost"));
        assert_eq!(s.robot, "Arm");
    }

    #[test]
    fn settings_validation_rejects_zero_timeouts_and_bad_attempts() {
        let zero = ClientSettings {
            receive_timeout: Duration::ZERO,
            ..ClientSettings::default()
        };
        assert!(zero.validate().is_err());
        let attempts = ClientSettings {
            udp_attempts: 8,
            ..ClientSettings::default()
        };
        assert!(attempts.validate().is_err());
    }
}

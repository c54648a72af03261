//! One owner per arm (issue 25): a connection that does not hold the arm
//! (TakeArm) gets `E_ACCESSDENIED` for every robot call that would change
//! the arm or its slave session, and changes nothing of the owner's: slave
//! mode, motor, receive and send formats, latched error. Reads stay open.
//! First sans-IO with a fake clock (exact: the owner's state compared field
//! by field), then over TCP and UDP with one client streaming 0x102 while
//! another sends every robot call.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hqp::bcap::sim::{
    CONTROLLER_HANDLE, ConnId, Controller, ROBOT_HANDLE, SERVO_ON_VARIABLE, SimController,
    SimSettings, SimStatus,
};
use hqp::bcap::{
    ArmLimits, BcapError, Client, ClientSettings, ControllerHandle, FuncId, Hresult, Request,
    RobotHandle, SessionSettings, SlaveMode, SlaveSession, Transport, Variant,
};

fn ms(t: f64) -> Duration {
    Duration::from_secs_f64(t * 1e-3)
}

fn bstr(s: &str) -> Variant {
    Variant::Bstr(s.into())
}

/// A J pose with J1 at `j1` \[deg\].
fn j(j1: f64) -> Variant {
    let mut v = vec![0.0; 8];
    v[0] = j1;
    Variant::R8Array(v)
}

/// The robot calls a stranger may try, each of which would change the arm
/// or its session if it were accepted.
fn writes() -> Vec<(&'static str, Variant)> {
    // The cases first: a stranger's slvMove ended the owner's slave
    // mode, its slvChangeMode 0 and Motor 0 stopped the owner, its formats
    // changed the owner's reply layout.
    vec![
        ("slvMove", j(0.0)),
        ("slvChangeMode", Variant::I4(0)),
        ("Motor", Variant::I4Array(vec![0, 0])),
        ("slvRecvFormat", Variant::I4(0x0002)),
        ("slvRecvFormat", Variant::I4Array(vec![0x0016, 1])),
        ("slvSendFormat", Variant::I4(0x0020)),
        ("slvChangeMode", Variant::I4(0x102)),
        ("slvChangeMode", Variant::I4(0x202)),
        ("Motor", Variant::I4Array(vec![1, 0])),
        ("TakeArm", Variant::I4Array(vec![0, 1])),
        ("GiveArm", Variant::Empty),
    ]
}

/// The reads, answered for everyone.
const READS: [&str; 3] = ["CurJnt", "HighCurJntEx", "CurPos"];

struct Sans {
    c: Controller,
    serial: u16,
}

impl Sans {
    fn call(&mut self, conn: u64, func: FuncId, args: Vec<Variant>, t: f64) -> Hresult {
        self.serial = self.serial.wrapping_add(1).max(1);
        let req = Request {
            serial: self.serial,
            reserved: 0,
            func,
            args,
        };
        self.c.handle(ConnId(conn), &req, ms(t)).reply.hresult
    }

    fn exec(&mut self, conn: u64, command: &str, param: Variant, t: f64) -> (Hresult, usize) {
        self.serial = self.serial.wrapping_add(1).max(1);
        let req = Request {
            serial: self.serial,
            reserved: 0,
            func: FuncId::RobotExecute,
            args: vec![Variant::I4(ROBOT_HANDLE), bstr(command), param],
        };
        let r = self.c.handle(ConnId(conn), &req, ms(t));
        let len = r.reply.value().map_or(0, |v| match v {
            Variant::R8Array(a) => a.len(),
            Variant::VariantArray(a) => a.len(),
            _ => 1,
        });
        (r.reply.hresult, len)
    }

    /// Service_Start, Controller_Connect, GetRobot for `conn`.
    fn open(&mut self, conn: u64, t: f64) {
        self.call(conn, FuncId::ServiceStart, vec![bstr("")], t);
        let args = vec![
            bstr(""),
            bstr("CaoProv.DENSO.VRC"),
            bstr("localhost"),
            bstr(""),
        ];
        assert_eq!(
            self.call(conn, FuncId::ControllerConnect, args, t),
            Hresult::S_OK
        );
        let args = vec![Variant::I4(CONTROLLER_HANDLE), bstr("Arm"), bstr("")];
        assert_eq!(
            self.call(conn, FuncId::ControllerGetRobot, args, t),
            Hresult::S_OK
        );
    }
}

/// What the owner's session is, without the counters.
fn owner_view(s: &SimStatus) -> (bool, bool, Option<i32>, Option<Hresult>, i32) {
    (
        s.motor_on,
        s.arm_taken,
        s.slave_mode,
        s.error_code,
        s.recv_format,
    )
}

/// Connection 1 takes the arm and streams 0x102 with a timestamped
/// receive format; connection 2, which never took it, sends every robot
/// call, a `@SERVO_ON` write and ClearError between the owner's moves. Every
/// one is refused with `E_ACCESSDENIED`, the owner's state is unchanged
/// after each, and the owner's moves keep succeeding with the same reply
/// layout.
#[test]
fn a_strangers_robot_calls_are_refused_and_change_nothing_sans_io() {
    let mut s = Sans {
        c: Controller::new(SimSettings::default()).unwrap(),
        serial: 0,
    };
    s.open(1, 0.0);
    s.open(2, 0.0);
    // The owner: receive format J + timestamp (0x0012), TakeArm, motor on, 0x102.
    for (command, param) in [
        ("slvRecvFormat", Variant::I4(0x0012)),
        ("TakeArm", Variant::I4Array(vec![0, 1])),
        ("Motor", Variant::I4Array(vec![1, 0])),
        ("slvChangeMode", Variant::I4(0x102)),
    ] {
        assert_eq!(s.exec(1, command, param, 0.0).0, Hresult::S_OK, "{command}");
    }
    let (hr, reply_len) = s.exec(1, "slvMove", j(0.0), 1.0);
    assert_eq!(hr, Hresult::S_OK);
    let before = owner_view(&s.c.status(ms(1.0)));
    assert_eq!(before, (true, true, Some(0x102), None, 0x0012));

    // The stranger opens a variable of its own to write @SERVO_ON.
    let args = vec![Variant::I4(ROBOT_HANDLE), bstr("@SERVO_ON"), bstr("")];
    assert_eq!(
        s.call(2, FuncId::RobotGetVariable, args, 1.0),
        Hresult::S_OK
    );

    let mut t = 2.0;
    let mut j1 = 0.0;
    for (command, param) in writes() {
        let (hr, _) = s.exec(2, command, param.clone(), t);
        assert_eq!(
            hr,
            Hresult::E_ACCESSDENIED,
            "stranger's {command} {param:?}"
        );
        assert_eq!(
            owner_view(&s.c.status(ms(t))),
            before,
            "stranger's {command} changed the owner's session"
        );
        // The owner goes on, 4 ms later, with the same reply layout.
        t += 4.0;
        j1 += 0.01;
        let (hr, len) = s.exec(1, "slvMove", j(j1), t);
        assert_eq!(
            hr,
            Hresult::S_OK,
            "owner's slvMove after the stranger's {command}"
        );
        assert_eq!(
            len, reply_len,
            "reply layout after the stranger's {command}"
        );
    }
    let put = vec![Variant::I4(SERVO_ON_VARIABLE), Variant::Bool(false)];
    assert_eq!(
        s.call(2, FuncId::VariablePutValue, put, t),
        Hresult::E_ACCESSDENIED
    );
    let clear = vec![
        Variant::I4(CONTROLLER_HANDLE),
        bstr("ClearError"),
        Variant::Empty,
    ];
    assert_eq!(
        s.call(2, FuncId::ControllerExecute, clear, t),
        Hresult::E_ACCESSDENIED
    );
    assert_eq!(owner_view(&s.c.status(ms(t))), before);
    for command in READS {
        assert_eq!(
            s.exec(2, command, Variant::Empty, t).0,
            Hresult::S_OK,
            "{command}"
        );
    }
    t += 4.0;
    assert_eq!(s.exec(1, "slvMove", j(j1 + 0.01), t).0, Hresult::S_OK);
    let after = s.c.status(ms(t));
    assert_eq!(after.slave_errors, 0);
    assert_eq!(owner_view(&after), before);
}

/// Once the owner gives the arm back, the other connection may take it:
/// the refusal is about ownership, not about who connected first.
#[test]
fn the_arm_passes_to_the_next_client_after_give_arm() {
    let mut s = Sans {
        c: Controller::new(SimSettings::default()).unwrap(),
        serial: 0,
    };
    s.open(1, 0.0);
    s.open(2, 0.0);
    assert_eq!(s.exec(1, "TakeArm", Variant::Empty, 0.0).0, Hresult::S_OK);
    assert_eq!(
        s.exec(2, "TakeArm", Variant::Empty, 0.0).0,
        Hresult::E_ACCESSDENIED
    );
    assert_eq!(
        s.exec(2, "GiveArm", Variant::Empty, 0.0).0,
        Hresult::E_ACCESSDENIED
    );
    assert!(s.c.status(ms(0.0)).arm_taken);
    assert_eq!(s.exec(1, "GiveArm", Variant::Empty, 0.0).0, Hresult::S_OK);
    assert_eq!(s.exec(2, "TakeArm", Variant::Empty, 0.0).0, Hresult::S_OK);
    assert_eq!(
        s.exec(2, "Motor", Variant::I4Array(vec![1, 0]), 0.0).0,
        Hresult::S_OK
    );
    assert_eq!(
        s.exec(1, "Motor", Variant::I4Array(vec![0, 0]), 0.0).0,
        Hresult::E_ACCESSDENIED
    );
    assert!(s.c.status(ms(0.0)).motor_on);
}

// ------------------------------------------------------------ over sockets

fn open_robot(client: &mut Client) -> (ControllerHandle, RobotHandle) {
    client
        .service_start(",WDT=400,InvokeTimeout=180000")
        .unwrap();
    let ctrl = client
        .controller_connect("", "CaoProv.DENSO.VRC", "localhost", "")
        .unwrap();
    let robot = client.controller_get_robot(ctrl, "Arm", "").unwrap();
    (ctrl, robot)
}

fn connect(sim: &SimController, transport: Transport) -> Client {
    match transport {
        Transport::Tcp => Client::connect_tcp(sim.tcp_addr(), ClientSettings::default()),
        Transport::Udp => Client::connect_udp(sim.udp_addr(), ClientSettings::default()),
    }
    .unwrap()
}

fn denied(result: Result<Variant, BcapError>, what: &str) {
    match result {
        Err(BcapError::Controller { hresult, .. }) if hresult == Hresult::E_ACCESSDENIED => {}
        other => panic!("{what}: expected E_ACCESSDENIED, got {other:?}"),
    }
}

/// The owner streams 0x102 over TCP for about a second; a second client
/// (TCP, then UDP) sends every robot call meanwhile, again and again. The
/// owner's session never fails and ends cleanly; every stranger's call is
/// refused.
#[test]
fn a_0x102_stream_survives_a_stranger_sending_every_robot_call() {
    for stranger_transport in [Transport::Tcp, Transport::Udp] {
        let sim =
            SimController::start("127.0.0.1:0".parse().unwrap(), SimSettings::default()).unwrap();
        let in_slave = Arc::new(AtomicBool::new(false));
        let done = Arc::new(AtomicBool::new(false));
        let stopped = Arc::new(AtomicBool::new(false));
        let owner = {
            let mut client = connect(&sim, Transport::Tcp);
            let (in_slave, done, stopped) = (in_slave.clone(), done.clone(), stopped.clone());
            std::thread::spawn(move || {
                let (_, robot) = open_robot(&mut client);
                let settings = SessionSettings {
                    command_timeout: Duration::from_millis(500),
                    period: Duration::from_millis(4),
                    ..SessionSettings::vs050(SlaveMode::Async)
                };
                let mut session = SlaveSession::start(&mut client, robot, settings).unwrap();
                in_slave.store(true, Ordering::SeqCst);
                let limits = ArmLimits::vs050();
                let mut q = session.measured().to_vec();
                let mut next = Instant::now();
                for i in 0..250 {
                    q[0] += 0.3 * limits.velocity[0] * 0.004;
                    session
                        .command(&q)
                        .unwrap_or_else(|e| panic!("owner's command {i}: {e:?}"));
                    // Paced at 4 ms without catching up: after a stall of
                    // this thread (a loaded CI host), a burst of queued
                    // steps would reach the controller as one step of
                    // several periods, past its velocity check
                    // (0x84204051), which is not what this test is about.
                    next = (next + Duration::from_millis(4)).max(Instant::now());
                    if let Some(wait) = next.checked_duration_since(Instant::now()) {
                        std::thread::sleep(wait);
                    }
                }
                let stats = session.stats();
                // The stranger stops before the arm is given back (it could
                // take it then, rightly).
                done.store(true, Ordering::SeqCst);
                let wait = Instant::now();
                while !stopped.load(Ordering::SeqCst) {
                    assert!(
                        wait.elapsed() < Duration::from_secs(30),
                        "stranger never stopped"
                    );
                    std::thread::yield_now();
                }
                session.finish().unwrap();
                stats
            })
        };
        let mut stranger = connect(&sim, stranger_transport);
        let (ctrl, robot) = open_robot(&mut stranger);
        let servo = stranger.robot_get_variable(robot, "@SERVO_ON").unwrap();
        let start = Instant::now();
        while !in_slave.load(Ordering::SeqCst) {
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "owner never started"
            );
            std::thread::yield_now();
        }
        let mut rounds = 0;
        while !done.load(Ordering::SeqCst) {
            for (command, param) in writes() {
                if done.load(Ordering::SeqCst) {
                    break;
                }
                denied(
                    stranger.robot_execute(robot, command, param.clone()),
                    &format!("{stranger_transport:?} stranger's {command} {param:?}"),
                );
            }
            denied(
                stranger
                    .variable_put_value(servo, Variant::Bool(false))
                    .map(|()| Variant::Empty),
                "@SERVO_ON = false",
            );
            denied(
                stranger.controller_execute(ctrl, "ClearError", Variant::Empty),
                "ClearError",
            );
            stranger
                .robot_execute(robot, "CurJnt", Variant::Empty)
                .unwrap();
            rounds += 1;
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "owner never ended"
            );
        }
        stopped.store(true, Ordering::SeqCst);
        let stats = owner.join().unwrap();
        assert!(rounds >= 1, "the stranger never got a call in");
        let status = sim.status();
        assert_eq!(status.slave_errors, 0, "{status:?}");
        assert_eq!(status.error_code, None);
        println!("{stranger_transport:?} stranger: {rounds} rounds of calls, owner {stats:?}");
    }
}

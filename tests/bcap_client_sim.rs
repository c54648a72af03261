//! The client and the slave-mode session against the simulated RC8, over TCP
//! and UDP on 127.0.0.1:0.

mod bcap_common;

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use hqp::bcap::codec::{self, Decoded};
use hqp::bcap::sim::{SimController, SimSettings};
use hqp::bcap::{
    ArmLimits, BcapError, Client, ClientSettings, ControllerHandle, FuncId, Hresult, LinkError,
    PoseType, Request, RobotHandle, SessionError, SessionSettings, SlaveMode, SlaveSession,
    Transport, Variant,
};

fn sim(settings: SimSettings) -> SimController {
    SimController::start("127.0.0.1:0".parse().unwrap(), settings).unwrap()
}

fn connect(sim: &SimController, transport: Transport, settings: ClientSettings) -> Client {
    match transport {
        Transport::Tcp => Client::connect_tcp(sim.tcp_addr(), settings),
        Transport::Udp => Client::connect_udp(sim.udp_addr(), settings),
    }
    .unwrap()
}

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

/// Slave-mode settings with a timeout that a loaded CI machine will not trip.
/// Async mode runs at a 4 ms caller period (twice the controller rate).
fn session_settings(mode: SlaveMode) -> SessionSettings {
    let period = match mode {
        SlaveMode::SyncWait => Duration::from_millis(8),
        SlaveMode::Async | SlaveMode::Buffered => Duration::from_millis(4),
    };
    SessionSettings {
        command_timeout: Duration::from_millis(500),
        period,
        ..SessionSettings::vs050(mode)
    }
}

/// Streams a ramp on J1 and J3 at half the velocity limit. In 0x202 each
/// reply carries the target itself. In 0x102 the loop is paced at the
/// session period (the caller's clock, as in a real control loop) and each
/// reply carries a pose commanded earlier: exactly one of the targets sent
/// before (or the start pose), never a newer one. How many commands it lags
/// depends on the scheduling of the machine, so that is not asserted.
fn stream_ramp(session: &mut SlaveSession<'_>, steps: usize) -> Vec<f64> {
    let limits = ArmLimits::vs050();
    let period = session.settings().period;
    let sync = session.settings().mode == SlaveMode::SyncWait;
    let step = |j: usize| 0.5 * limits.velocity[j] * period.as_secs_f64();
    let mut q = session.measured().to_vec();
    let mut sent = vec![q.clone()];
    let mut next = Instant::now();
    for _ in 0..steps {
        q[0] += step(0);
        q[2] -= step(2);
        let measured = session.command(&q).unwrap().to_vec();
        let same = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-9);
        if sync {
            assert!(same(&measured, &q), "measured {measured:?} vs target {q:?}");
        } else {
            assert!(
                sent.iter().any(|t| same(t, &measured)),
                "measured {measured:?} is no earlier target"
            );
        }
        sent.push(q.clone());
        if !sync {
            next += period;
            std::thread::sleep(next.saturating_duration_since(Instant::now()));
        }
    }
    q
}

fn full_slave_sequence(transport: Transport, mode: SlaveMode) {
    let sim = sim(SimSettings::default());
    let mut client = connect(&sim, transport, ClientSettings::default());
    let (ctrl, robot) = open_robot(&mut client);
    let mut session = SlaveSession::start(&mut client, robot, session_settings(mode)).unwrap();
    assert_eq!(session.measured(), &[0.0; 6]);
    let status = sim.status();
    assert_eq!(status.slave_mode, Some(mode.word()));
    assert!(status.motor_on && status.arm_taken);
    let last = stream_ramp(&mut session, 25);
    session.finish().unwrap();

    let status = sim.status();
    assert_eq!(status.slave_mode, None);
    assert!(!status.arm_taken);
    let lag = match mode {
        SlaveMode::SyncWait => 1e-9,
        SlaveMode::Async | SlaveMode::Buffered => 0.05,
    };
    for (j, t) in status.joints.iter().zip(&last) {
        assert!((j - t).abs() < lag, "{j} vs {t}");
    }
    assert!(status.joints[0] > 0.1, "the arm moved: {:?}", status.joints);
    // The client got its own timeouts back.
    assert_eq!(client.settings(), &ClientSettings::default());
    client.robot_release(robot).unwrap();
    client.controller_disconnect(ctrl).unwrap();
    client.service_stop().unwrap();
}

#[test]
fn full_slave_mode_sequence_over_tcp_sync_wait() {
    full_slave_sequence(Transport::Tcp, SlaveMode::SyncWait);
}

#[test]
fn full_slave_mode_sequence_over_udp_sync_wait() {
    full_slave_sequence(Transport::Udp, SlaveMode::SyncWait);
}

#[test]
fn full_slave_mode_sequence_over_udp_async() {
    full_slave_sequence(Transport::Udp, SlaveMode::Async);
}

#[test]
fn full_slave_mode_sequence_over_tcp_async() {
    full_slave_sequence(Transport::Tcp, SlaveMode::Async);
}

#[test]
fn sync_wait_is_paced_by_the_controller_cycle() {
    let sim = sim(SimSettings::default());
    let mut client = connect(&sim, Transport::Udp, ClientSettings::default());
    let (_, robot) = open_robot(&mut client);
    let mut session =
        SlaveSession::start(&mut client, robot, session_settings(SlaveMode::SyncWait)).unwrap();
    let t0 = Instant::now();
    stream_ramp(&mut session, 10);
    // Ten consumed targets need at least nine further 8 ms cycles.
    assert!(
        t0.elapsed() >= Duration::from_millis(72),
        "{:?}",
        t0.elapsed()
    );
}

#[test]
fn controller_hresult_arrives_as_the_controller_error() {
    for transport in [Transport::Tcp, Transport::Udp] {
        let sim = sim(SimSettings::default());
        let mut client = connect(&sim, transport, ClientSettings::default());
        let (ctrl, _) = open_robot(&mut client);
        let err = client
            .controller_get_robot(ControllerHandle(99), "Arm", "")
            .unwrap_err();
        assert_eq!(
            err,
            BcapError::Controller {
                func: FuncId::ControllerGetRobot,
                hresult: Hresult::E_HANDLE
            }
        );
        // slvMove outside slave mode; the reply carries argc 1 (VT_EMPTY).
        let robot = client.controller_get_robot(ctrl, "", "").unwrap();
        let pose = Variant::R8Array(vec![0.0; 8]);
        let err = client.robot_execute(robot, "slvMove", pose).unwrap_err();
        assert_eq!(
            err,
            BcapError::Controller {
                func: FuncId::RobotExecute,
                hresult: Hresult::E_NOT_IN_SLAVE_MODE
            }
        );
        // A function the simulator does not implement: argc 0.
        let err = client
            .call(FuncId::RobotHalt, &[Variant::I4(robot.0)])
            .unwrap_err();
        assert!(matches!(
            err,
            BcapError::Controller {
                hresult: Hresult::E_NOTIMPL,
                ..
            }
        ));
        // The client is still usable.
        assert!(
            client
                .robot_execute(robot, "CurJnt", Variant::Empty)
                .is_ok()
        );
    }
}

#[test]
fn refused_targets_are_never_sent_and_keep_the_session() {
    let sim = sim(SimSettings::default());
    let mut client = connect(&sim, Transport::Tcp, ClientSettings::default());
    let (_, robot) = open_robot(&mut client);
    let mut session =
        SlaveSession::start(&mut client, robot, session_settings(SlaveMode::Async)).unwrap();
    let executed = sim.status().requests_executed;
    let limits = ArmLimits::vs050();
    let max_step = limits.velocity[1] * session.settings().period.as_secs_f64();

    let mut q = vec![0.0; 6];
    q[1] = 1.5 * max_step;
    let err = session.command(&q).unwrap_err();
    assert!(
        matches!(err, SessionError::JointStep { joint: 1, .. }),
        "{err:?}"
    );
    q[1] = 0.0;
    q[5] = limits.upper[5] + 0.01;
    assert!(matches!(
        session.command(&q).unwrap_err(),
        SessionError::JointLimit { joint: 5, .. }
    ));
    assert_eq!(
        session.command(&[0.0; 5]).unwrap_err(),
        SessionError::JointCount {
            expected: 6,
            got: 5
        }
    );
    q[5] = f64::NAN;
    assert_eq!(
        session.command(&q).unwrap_err(),
        SessionError::NotFinite { joint: 5 }
    );
    assert_eq!(sim.status().requests_executed, executed, "nothing was sent");

    q[5] = 0.0;
    q[1] = 0.9 * max_step;
    assert!(session.command(&q).is_ok());
    assert!(session.is_active());
}

#[test]
fn late_command_leaves_slave_mode_and_gives_the_arm_back() {
    let sim = sim(SimSettings {
        late_command_deadline: Duration::from_nanos(1),
        ..SimSettings::default()
    });
    let mut client = connect(&sim, Transport::Udp, ClientSettings::default());
    let (_, robot) = open_robot(&mut client);
    let mut session =
        SlaveSession::start(&mut client, robot, session_settings(SlaveMode::SyncWait)).unwrap();
    let q = session.measured().to_vec();
    session.command(&q).unwrap();
    // A cycle with no target: at least two 8 ms cycles without a slvMove.
    std::thread::sleep(Duration::from_millis(30));
    let err = session.command(&q).unwrap_err();
    assert_eq!(
        err,
        SessionError::Bcap(BcapError::Controller {
            func: FuncId::RobotExecute,
            hresult: Hresult::E_SLAVE_COMMAND_LATE
        })
    );
    assert!(!session.is_active());
    assert_eq!(session.command(&q).unwrap_err(), SessionError::Closed);
    drop(session);
    let status = sim.status();
    assert_eq!(status.slave_mode, None);
    assert!(!status.arm_taken);
}

#[test]
fn controller_leaves_slave_mode_when_targets_stop_arriving() {
    let sim = sim(SimSettings {
        late_command_deadline: Duration::from_nanos(1),
        ..SimSettings::default()
    });
    let mut client = connect(&sim, Transport::Tcp, ClientSettings::default());
    let (_, robot) = open_robot(&mut client);
    let mut session =
        SlaveSession::start(&mut client, robot, session_settings(SlaveMode::Async)).unwrap();
    let q = session.measured().to_vec();
    session.command(&q).unwrap();
    // No further target: two cycles later the 1 ns deadline has passed.
    std::thread::sleep(Duration::from_millis(30));
    assert_eq!(sim.status().slave_mode, None);
    assert_eq!(sim.status().error_code, Some(Hresult::E_SLAVE_COMMAND_LATE));
    let err = session.command(&q).unwrap_err();
    assert!(matches!(
        err,
        SessionError::Bcap(BcapError::Controller {
            hresult: Hresult::E_SLAVE_COMMAND_LATE,
            ..
        })
    ));
    drop(session);
    let status = sim.status();
    assert_eq!(status.slave_mode, None);
    assert!(!status.arm_taken);
}

#[test]
fn simulator_enforces_pose_length_and_velocity_limits() {
    let sim = sim(SimSettings::default());
    let mut client = connect(&sim, Transport::Tcp, ClientSettings::default());
    let (_, robot) = open_robot(&mut client);
    let enter = |client: &mut Client| {
        client
            .robot_execute(robot, "TakeArm", Variant::I4Array(vec![0, 1]))
            .unwrap();
        client
            .robot_execute(robot, "Motor", Variant::I4Array(vec![1, 0]))
            .unwrap();
        client
            .robot_execute(robot, "slvChangeMode", Variant::I4(0x202))
            .unwrap();
    };
    enter(&mut client);
    // Seven values is a valid encoding but not a J pose.
    let seven = Variant::R8Array(vec![0.0; 7]);
    let err = client.robot_execute(robot, "slvMove", seven).unwrap_err();
    assert!(matches!(
        err,
        BcapError::Controller {
            hresult: Hresult::E_INVALIDARG,
            ..
        }
    ));
    assert_eq!(sim.status().slave_mode, None, "errors leave slave mode");

    client
        .robot_execute(robot, "slvChangeMode", Variant::I4(0x202))
        .unwrap();
    let mut pose = vec![0.0; 8];
    pose[2] = 5.0; // [deg], far above 2.858 rad/s × 8 ms ≈ 1.31 deg
    let err = client
        .robot_execute(robot, "slvMove", Variant::R8Array(pose))
        .unwrap_err();
    assert_eq!(
        err,
        BcapError::Controller {
            func: FuncId::RobotExecute,
            hresult: Hresult::joint_velocity_too_large(3)
        }
    );
    let status = sim.status();
    assert_eq!(status.slave_mode, None);
    // The controller error is latched: re-entry and motor on are refused
    // with it until ClearError.
    assert_eq!(
        status.error_code,
        Some(Hresult::joint_velocity_too_large(3))
    );
    assert!(!status.motor_on);
    let err = client
        .robot_execute(robot, "slvChangeMode", Variant::I4(0x202))
        .unwrap_err();
    assert_eq!(
        err,
        BcapError::Controller {
            func: FuncId::RobotExecute,
            hresult: Hresult::joint_velocity_too_large(3)
        }
    );
    client
        .controller_execute(ControllerHandle(1), "ClearError", Variant::Empty)
        .unwrap();
    client
        .robot_execute(robot, "Motor", Variant::I4Array(vec![1, 0]))
        .unwrap();
    assert_eq!(sim.status().error_code, None);

    // Without the arm, slave mode is refused.
    client
        .robot_execute(robot, "GiveArm", Variant::Empty)
        .unwrap();
    let err = client
        .robot_execute(robot, "slvChangeMode", Variant::I4(0x202))
        .unwrap_err();
    assert!(matches!(
        err,
        BcapError::Controller {
            hresult: Hresult::E_ACCESSDENIED,
            ..
        }
    ));
}

#[test]
fn serves_tcp_clients_in_turn_and_cleans_up_after_each() {
    let sim = sim(SimSettings::default());
    {
        let mut first = connect(&sim, Transport::Tcp, ClientSettings::default());
        let (_, robot) = open_robot(&mut first);
        first
            .robot_execute(robot, "TakeArm", Variant::Empty)
            .unwrap();
        // Dropped while holding the arm.
    }
    // The simulator frees the arm when it has seen the connection close (its
    // connection thread may run later under load): wait for that, bounded,
    // since a client that does not hold the arm is refused robot calls.
    let start = Instant::now();
    while sim.status().tcp_connections_closed < 1 {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the first connection never closed"
        );
        std::thread::yield_now();
    }
    assert!(!sim.status().arm_taken);
    let mut second = connect(&sim, Transport::Tcp, ClientSettings::default());
    let (_, robot) = open_robot(&mut second);
    let mut session =
        SlaveSession::start(&mut second, robot, session_settings(SlaveMode::SyncWait)).unwrap();
    stream_ramp(&mut session, 3);
    session.finish().unwrap();
    assert_eq!(sim.status().tcp_connections, 2);
}

#[test]
fn heartbeats_keep_a_long_call_alive() {
    for transport in [Transport::Tcp, Transport::Udp] {
        let sim = sim(SimSettings {
            motor_on_delay: Duration::from_millis(600),
            ..SimSettings::default()
        });
        let settings = ClientSettings {
            receive_timeout: Duration::from_millis(300),
            udp_attempts: 1,
            ..ClientSettings::default()
        };
        let mut client = connect(&sim, transport, settings);
        client.service_start("WDT=100").unwrap();
        let ctrl = client
            .controller_connect("", "caoProv.DENSO.VRC", "localhost", "")
            .unwrap();
        let robot = client.controller_get_robot(ctrl, "Arm", "").unwrap();
        let t0 = Instant::now();
        client
            .robot_execute(robot, "Motor", Variant::I4Array(vec![1, 0]))
            .unwrap();
        assert!(t0.elapsed() >= Duration::from_millis(600));
        assert!(sim.status().motor_on);
    }
}

#[test]
fn tcp_timeout_between_frames_keeps_the_client_usable() {
    let sim = sim(SimSettings {
        motor_on_delay: Duration::from_millis(400),
        ..SimSettings::default()
    });
    let settings = ClientSettings {
        receive_timeout: Duration::from_millis(100),
        ..ClientSettings::default()
    };
    let mut client = connect(&sim, Transport::Tcp, settings);
    client.service_start("").unwrap(); // no WDT: no heartbeats
    let ctrl = client
        .controller_connect("", "CaoProv.DENSO.VRC", "localhost", "")
        .unwrap();
    let robot = client.controller_get_robot(ctrl, "Arm", "").unwrap();
    let err = client
        .robot_execute(robot, "Motor", Variant::I4Array(vec![1, 0]))
        .unwrap_err();
    assert!(matches!(err, BcapError::Link(LinkError::Timeout { .. })));
    assert!(client.is_connected());
    // The late Motor reply arrives first and is dropped as stale.
    let mut slow = client.settings().clone();
    slow.receive_timeout = Duration::from_secs(3);
    client.set_settings(slow).unwrap();
    let value = client
        .robot_execute(robot, "CurJnt", Variant::Empty)
        .unwrap();
    assert_eq!(value.as_r8_slice().map(<[f64]>::len), Some(8));
}

#[test]
fn udp_retransmission_gets_the_cached_reply_without_executing_again() {
    let sim = sim(SimSettings::default());
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.connect(sim.udp_addr()).unwrap();
    let send = |serial: u16, reserved: u16| {
        let req = Request {
            serial,
            reserved,
            func: FuncId::ServiceStart,
            args: vec![Variant::Bstr(String::new())],
        };
        let mut buf = Vec::new();
        codec::encode_request(&req, &mut buf).unwrap();
        socket.send(&buf).unwrap();
        let mut rx = [0u8; 512];
        let n = socket.recv(&mut rx).unwrap();
        match codec::decode_reply(&rx[..n]).unwrap() {
            Decoded::Complete { message, .. } => message,
            Decoded::Incomplete { .. } => panic!("partial"),
        }
    };
    let first = send(4, 4);
    let executed = sim.status().requests_executed;
    let retry = send(5, 4);
    let third = send(6, 4);
    assert_eq!((first.serial, retry.serial, third.serial), (4, 5, 6));
    assert_eq!(retry.hresult, first.hresult);
    assert_eq!(
        sim.status().requests_executed,
        executed,
        "retries not executed"
    );
    send(7, 7);
    assert_eq!(sim.status().requests_executed, executed + 1);
}

#[test]
fn shutdown_joins_and_closes_open_connections() {
    let sim = sim(SimSettings::default());
    let mut client = connect(&sim, Transport::Tcp, ClientSettings::default());
    client.service_start("").unwrap();
    sim.shutdown();
    let err = client.service_stop().unwrap_err();
    assert!(matches!(err, BcapError::Link(_)), "{err:?}");
    // Dropping a never-used simulator also returns.
    drop(self::sim(SimSettings::default()));
}

/// A flange pose from the P or T part of a reply (wire units).
fn flange_of(pose: &[f64]) -> nalgebra::Isometry3<f64> {
    let t = nalgebra::Translation3::new(pose[0] * 1e-3, pose[1] * 1e-3, pose[2] * 1e-3);
    let r = if pose.len() == 7 {
        nalgebra::UnitQuaternion::from_euler_angles(
            pose[3].to_radians(),
            pose[4].to_radians(),
            pose[5].to_radians(),
        )
    } else {
        let o = nalgebra::Vector3::new(pose[3], pose[4], pose[5]);
        let a = nalgebra::Vector3::new(pose[6], pose[7], pose[8]);
        let m = nalgebra::Matrix3::from_columns(&[o.cross(&a), o, a]);
        nalgebra::UnitQuaternion::from_matrix(&m)
    };
    nalgebra::Isometry3::from_parts(t, r)
}

#[test]
fn p_and_t_targets_stream_through_the_session() {
    for (pose, recv_format, axis) in [(PoseType::P, 0x0014, 0), (PoseType::T, 0x0015, 2)] {
        let sim = sim(SimSettings {
            initial_joints: vec![0.0, 0.3, 1.6, 0.0, 0.8, 0.0],
            ..SimSettings::default()
        });
        let mut client = connect(&sim, Transport::Tcp, ClientSettings::default());
        let (_, robot) = open_robot(&mut client);
        let cur_pos = client
            .robot_execute(robot, "CurPos", Variant::Empty)
            .unwrap();
        let start = flange_of(cur_pos.as_r8_slice().unwrap());
        let settings = SessionSettings {
            pose,
            recv_format,
            ..session_settings(SlaveMode::SyncWait)
        };
        let mut session = SlaveSession::start(&mut client, robot, settings).unwrap();
        assert_eq!(sim.status().slave_mode, Some(0x200 | pose.code()));
        // Joints are refused on a P/T session, before anything is sent.
        let q = session.measured().to_vec();
        assert!(matches!(
            session.command(&q),
            Err(SessionError::InvalidSettings { .. })
        ));
        let mut target = start;
        for _ in 0..10 {
            target.translation.vector[axis] += 0.5e-3;
            session.command_pose(&target).unwrap();
        }
        assert_eq!(session.measured_pose().len(), pose.values());
        let reached = flange_of(session.measured_pose());
        let moved = reached.translation.vector - start.translation.vector;
        assert!(
            (moved[axis] - 5e-3).abs() < 1e-9,
            "{pose:?}: moved {moved:?}"
        );
        assert!(
            moved.norm() - moved[axis].abs() < 1e-9,
            "along one axis only"
        );
        assert!(reached.rotation.angle_to(&start.rotation) < 1e-9);
        assert!(session.timestamp().is_some());
        assert_ne!(session.measured(), q.as_slice(), "the joints moved");
        session.finish().unwrap();
    }
}

//! The slave-mode session when the controller fails: frozen (stops
//! answering) or killed, over TCP and UDP, with the client's default 3 s x 5
//! timeouts. Each fault ends in a typed error within a stated bound:
//! detection (`command_timeout`, times the attempts on UDP) plus the
//! clean-up budget (1 s by default). Also: ROS-style recovery after a late
//! command, a controller left in another receive format, and mode 0's full
//! buffer.

use std::time::{Duration, Instant};

use hqp::bcap::sim::{SimController, SimSettings};
use hqp::bcap::{
    BcapError, Client, ClientSettings, ControllerHandle, ControllerSettings, Hresult, LinkError,
    Recovery, RobotHandle, SessionError, SessionSettings, SlaveMode, SlaveSession, Transport,
    Variant,
};

const COMMAND_TIMEOUT: Duration = Duration::from_millis(50);
/// Slack for a loaded machine on top of each bound.
const SLACK: Duration = Duration::from_secs(1);

fn sim(settings: SimSettings) -> SimController {
    SimController::start("127.0.0.1:0".parse().unwrap(), settings).unwrap()
}

fn connect(sim: &SimController, transport: Transport) -> (Client, ControllerHandle, RobotHandle) {
    let mut client = match transport {
        Transport::Tcp => Client::connect_tcp(sim.tcp_addr(), ClientSettings::default()),
        Transport::Udp => Client::connect_udp(sim.udp_addr(), ClientSettings::default()),
    }
    .unwrap();
    let (ctrl, robot) = client.open(&ControllerSettings::default()).unwrap();
    (client, ctrl, robot)
}

fn settings(mode: SlaveMode) -> SessionSettings {
    SessionSettings {
        command_timeout: COMMAND_TIMEOUT,
        period: Duration::from_millis(4),
        ..SessionSettings::vs050(mode)
    }
}

/// The detection bound of one slvMove: the timeout, times the attempts on UDP.
fn detection(transport: Transport, s: &SessionSettings) -> Duration {
    match transport {
        Transport::Tcp => s.command_timeout,
        Transport::Udp => s.command_timeout * u32::from(s.command_attempts),
    }
}

/// Streams `n` targets (J1 ramp) paced at 4 ms; returns the last target.
fn stream(session: &mut SlaveSession<'_>, n: usize) -> Vec<f64> {
    let mut q = session.last_target().to_vec();
    for _ in 0..n {
        q[0] += 0.002;
        session.command(&q).unwrap();
        if session.settings().mode != SlaveMode::SyncWait {
            std::thread::sleep(Duration::from_millis(4));
        }
    }
    q
}

/// Sends one more target to a controller that has failed; returns the
/// error, how long it took to come, the clean-up's result and its time.
fn fail_then_finish(
    mut session: SlaveSession<'_>,
    q: &mut [f64],
) -> (SessionError, Duration, Result<(), SessionError>, Duration) {
    q[0] += 0.002;
    let t0 = Instant::now();
    let err = session.command(q).unwrap_err();
    let reported = t0.elapsed();
    assert!(!session.is_active());
    let t1 = Instant::now();
    let cleanup = session.finish();
    (err, reported, cleanup, t1.elapsed())
}

fn frozen_controller(transport: Transport) {
    let sim = sim(SimSettings::default());
    let (mut client, ctrl, robot) = connect(&sim, transport);
    let s = settings(SlaveMode::Async);
    let (detect, budget) = (detection(transport, &s), s.cleanup_budget);
    let mut session = SlaveSession::start(&mut client, robot, s).unwrap();
    let mut q = stream(&mut session, 20);
    sim.set_frozen(true);
    let (err, reported, cleanup, cleaned) = fail_then_finish(session, &mut q);
    assert!(
        matches!(
            err,
            SessionError::Bcap(BcapError::Link(LinkError::Timeout { .. }))
        ),
        "{err:?}"
    );
    println!(
        "frozen controller over {transport:?}: `{err}` reported after {reported:?} (bound {detect:?}), clean-up `{cleanup:?}` took {cleaned:?} (budget {budget:?})"
    );
    assert!(
        reported >= detect && reported < detect + SLACK,
        "{reported:?}"
    );
    assert!(matches!(
        cleanup,
        Err(SessionError::Bcap(BcapError::Link(
            LinkError::Timeout { .. }
        )))
    ));
    assert!(cleaned < budget + SLACK, "{cleaned:?}");
    // The client has its own settings back and is reusable once the
    // controller answers again.
    assert_eq!(client.settings(), &ClientSettings::default());
    assert!(client.is_connected());
    sim.set_frozen(false);
    let value = client
        .robot_execute(robot, "CurJnt", Variant::Empty)
        .unwrap();
    assert_eq!(value.as_r8_slice().map(<[f64]>::len), Some(8));
    client.close_objects(ctrl, robot).unwrap();
}

#[test]
fn frozen_controller_over_tcp_is_reported_and_cleaned_up_within_the_bound() {
    frozen_controller(Transport::Tcp);
}

#[test]
fn frozen_controller_over_udp_is_reported_and_cleaned_up_within_the_bound() {
    frozen_controller(Transport::Udp);
}

fn killed_controller(transport: Transport) {
    let sim = sim(SimSettings::default());
    let (mut client, _, robot) = connect(&sim, transport);
    let s = settings(SlaveMode::Async);
    let (detect, budget) = (detection(transport, &s), s.cleanup_budget);
    let mut session = SlaveSession::start(&mut client, robot, s).unwrap();
    let mut q = stream(&mut session, 10);
    sim.shutdown();
    let (err, reported, cleanup, cleaned) = fail_then_finish(session, &mut q);
    assert!(
        matches!(err, SessionError::Bcap(BcapError::Link(_))),
        "{err:?}"
    );
    println!(
        "killed controller over {transport:?}: `{err}` reported after {reported:?} (bound {detect:?}), clean-up `{cleanup:?}` took {cleaned:?} (budget {budget:?})"
    );
    assert!(reported < detect + SLACK, "{reported:?}");
    assert!(cleaned < budget + SLACK, "{cleaned:?}");
    if transport == Transport::Tcp {
        assert!(!client.is_connected(), "TCP: the client is closed");
    }
    // Either way a further call fails at once or within its own timeout, typed.
    let t1 = Instant::now();
    let mut quick = client.settings().clone();
    quick.receive_timeout = Duration::from_millis(100);
    quick.udp_attempts = 1;
    client.set_settings(quick).unwrap();
    assert!(client.service_stop().is_err());
    assert!(t1.elapsed() < Duration::from_millis(100) + SLACK);
}

#[test]
fn killed_controller_over_tcp_is_reported_within_the_bound() {
    killed_controller(Transport::Tcp);
}

#[test]
fn killed_controller_over_udp_is_reported_within_the_bound() {
    killed_controller(Transport::Udp);
}

#[test]
fn a_late_command_is_recovered_when_asked_and_ends_the_session_otherwise() {
    for recover in [true, false] {
        let sim = sim(SimSettings {
            late_command_deadline: Duration::from_millis(20),
            ..SimSettings::default()
        });
        let (mut client, ctrl, robot) = connect(&sim, Transport::Udp);
        let s = SessionSettings {
            recovery: if recover {
                Recovery::Reenter { controller: ctrl }
            } else {
                Recovery::Off
            },
            ..settings(SlaveMode::SyncWait)
        };
        let mut session = SlaveSession::start(&mut client, robot, s).unwrap();
        let mut q = stream(&mut session, 5);
        std::thread::sleep(Duration::from_millis(60)); // the loop stalls
        q[0] += 0.002;
        let err = session.command(&q).unwrap_err();
        if recover {
            assert_eq!(
                err,
                SessionError::Recovered {
                    hresult: Hresult::E_SLAVE_COMMAND_LATE
                }
            );
            assert!(session.is_active());
            assert_eq!(session.stats().recoveries, 1);
            let status = sim.status();
            assert_eq!(status.slave_mode, Some(0x202));
            assert_eq!(status.error_code, None, "ClearError ran");
            assert!(status.motor_on);
            // The session restarts from the pose the controller reports.
            assert_eq!(session.last_target(), status.joints.as_slice());
            let last = stream(&mut session, 10);
            assert!((sim.status().joints[0] - last[0]).abs() < 1e-9);
            session.finish().unwrap();
        } else {
            assert_eq!(
                err,
                SessionError::Bcap(BcapError::Controller {
                    func: hqp::bcap::FuncId::RobotExecute,
                    hresult: Hresult::E_SLAVE_COMMAND_LATE
                })
            );
            assert!(!session.is_active());
            drop(session);
            let status = sim.status();
            assert_eq!(status.slave_mode, None);
            assert!(!status.arm_taken);
            assert_eq!(status.error_code, Some(Hresult::E_SLAVE_COMMAND_LATE));
        }
    }
}

#[test]
fn a_controller_left_in_the_ros_receive_format_still_streams() {
    let sim = sim(SimSettings {
        initial_recv_format: 0x0124,
        ..SimSettings::default()
    });
    let (mut client, _, robot) = connect(&sim, Transport::Udp);
    // What the session would otherwise meet: a VARIANT array per slvMove.
    client
        .robot_execute(robot, "TakeArm", Variant::I4Array(vec![0, 1]))
        .unwrap();
    client
        .robot_execute(robot, "Motor", Variant::I4Array(vec![1, 0]))
        .unwrap();
    client
        .robot_execute(robot, "slvChangeMode", Variant::I4(0x102))
        .unwrap();
    let raw = client
        .robot_execute(robot, "slvMove", Variant::R8Array(vec![0.0; 8]))
        .unwrap();
    assert!(
        matches!(raw, Variant::VariantArray(ref v) if v.len() == 3),
        "{raw:?}"
    );
    client
        .robot_execute(robot, "slvChangeMode", Variant::I4(0))
        .unwrap();

    let mut session = SlaveSession::start(&mut client, robot, settings(SlaveMode::Async)).unwrap();
    assert_eq!(sim.status().recv_format, 0x0002, "set on entry");
    let last = stream(&mut session, 30);
    std::thread::sleep(Duration::from_millis(20));
    assert!((sim.status().joints[0] - last[0]).abs() < 1e-9);
    assert!(session.measured_pose().is_empty());
    session.finish().unwrap();

    // Asking for the SAMPLES' 0x0014 (timestamp, P then J) works too.
    let s = SessionSettings {
        recv_format: 0x0014,
        ..settings(SlaveMode::SyncWait)
    };
    let mut session = SlaveSession::start(&mut client, robot, s).unwrap();
    stream(&mut session, 5);
    assert_eq!(session.measured_pose().len(), 7, "X, Y, Z, RX, RY, RZ, FIG");
    let t1 = session.timestamp().unwrap();
    stream(&mut session, 5);
    let t2 = session.timestamp().unwrap();
    assert!(
        t2 - t1 >= 5 * 8,
        "a 0x202 reply per 8 ms cycle: {t1} -> {t2} ms"
    );
    session.finish().unwrap();
    assert_eq!(sim.status().recv_format, 0x0014);
}

#[test]
fn mode_0_buffer_full_keeps_the_session_in_slave_mode() {
    let sim = sim(SimSettings::default());
    let (mut client, _, robot) = connect(&sim, Transport::Tcp);
    let s = SessionSettings {
        command_timeout: Duration::from_millis(500),
        ..settings(SlaveMode::Buffered)
    };
    let mut session = SlaveSession::start(&mut client, robot, s).unwrap();
    assert_eq!(sim.status().slave_mode, Some(0x002));
    let mut q = session.last_target().to_vec();
    // Faster than the controller: the 3-target buffer fills.
    let mut full = 0;
    for _ in 0..10 {
        q[0] += 0.002;
        match session.command(&q) {
            Ok(_) => {}
            Err(SessionError::BufferFull) => {
                full += 1;
                q[0] -= 0.002; // not taken: send it again later
            }
            Err(e) => panic!("{e}"),
        }
    }
    assert!(full > 0, "a burst of 10 overflows 3 buffers");
    assert!(session.is_active());
    assert_eq!(session.stats().buffer_full, full);
    assert_eq!(sim.status().slave_mode, Some(0x002));
    // Next cycle there is room again.
    std::thread::sleep(Duration::from_millis(10));
    q[0] += 0.002;
    session.command(&q).unwrap();
    session.finish().unwrap();
}

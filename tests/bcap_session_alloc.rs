//! `SlaveSession::command` allocates nothing per tick once warmed up: the
//! reply is decoded into the session's own buffers
//! (`codec::decode_reply_into`), over TCP and UDP, in 0x102 and 0x202,
//! with a bare and a VARIANT-array receive format. The counting allocator
//! counts this thread only, so the simulator's threads do not count.

mod counting_allocator;

use std::time::Duration;

use counting_allocator::count as allocations_in;
use hqp::bcap::codec::{self, Decoded};
use hqp::bcap::sim::{SimController, SimSettings};
use hqp::bcap::{
    Client, ClientSettings, ControllerSettings, Hresult, PoseType, Reply, SessionSettings,
    SlaveMode, SlaveSession, Transport, Variant,
};

fn run(transport: Transport, mode: SlaveMode, recv_format: i32) -> usize {
    let sim = SimController::start("127.0.0.1:0".parse().unwrap(), SimSettings::default()).unwrap();
    let mut client = match transport {
        Transport::Tcp => Client::connect_tcp(sim.tcp_addr(), ClientSettings::default()),
        Transport::Udp => Client::connect_udp(sim.udp_addr(), ClientSettings::default()),
    }
    .unwrap();
    let (_, robot) = client.open(&ControllerSettings::default()).unwrap();
    let settings = SessionSettings {
        command_timeout: Duration::from_millis(500),
        period: Duration::from_millis(8),
        recv_format,
        ..SessionSettings::vs050(mode)
    };
    let mut session = SlaveSession::start(&mut client, robot, settings).unwrap();
    let mut q = session.measured().to_vec();
    // 0x102 runs at the caller's rate: 500 Hz, 1 mrad per tick (0.5 rad/s).
    let mut tick = |q: &mut Vec<f64>| {
        q[0] += 0.001;
        session.command(q).unwrap();
        if mode == SlaveMode::Async {
            std::thread::sleep(Duration::from_millis(2));
        }
    };
    for _ in 0..10 {
        tick(&mut q); // warm-up: buffers reach their size
    }
    let (n, ()) = allocations_in(|| {
        for _ in 0..50 {
            tick(&mut q);
        }
    });
    n
}

#[test]
fn slave_commands_allocate_nothing_per_tick() {
    for (transport, mode, format) in [
        (Transport::Tcp, SlaveMode::Async, 0x0002),
        (Transport::Udp, SlaveMode::Async, 0x0002),
        (Transport::Udp, SlaveMode::SyncWait, 0x0002),
        (Transport::Tcp, SlaveMode::SyncWait, 0x0124),
        (Transport::Udp, SlaveMode::Async, 0x0014),
    ] {
        let n = run(transport, mode, format);
        assert_eq!(
            n, 0,
            "{transport:?} {mode:?} recv format {format:#06x}: {n} allocations in 50 commands"
        );
    }
}

#[test]
fn p_pose_commands_allocate_nothing_per_tick() {
    let sim = SimController::start(
        "127.0.0.1:0".parse().unwrap(),
        SimSettings {
            initial_joints: vec![0.0, 0.3, 1.6, 0.0, 0.8, 0.0],
            ..SimSettings::default()
        },
    )
    .unwrap();
    let mut client = Client::connect_udp(sim.udp_addr(), ClientSettings::default()).unwrap();
    let (_, robot) = client.open(&ControllerSettings::default()).unwrap();
    let p = client
        .robot_execute(robot, "CurPos", Variant::Empty)
        .unwrap();
    let p = p.as_r8_slice().unwrap().to_vec();
    let mut target = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(p[0] * 1e-3, p[1] * 1e-3, p[2] * 1e-3),
        nalgebra::UnitQuaternion::from_euler_angles(
            p[3].to_radians(),
            p[4].to_radians(),
            p[5].to_radians(),
        ),
    );
    let settings = SessionSettings {
        command_timeout: Duration::from_millis(500),
        pose: PoseType::P,
        recv_format: 0x0014,
        ..SessionSettings::vs050(SlaveMode::SyncWait)
    };
    let mut session = SlaveSession::start(&mut client, robot, settings).unwrap();
    let mut tick = || {
        target.translation.vector.x += 0.1e-3;
        session.command_pose(&target).unwrap();
    };
    for _ in 0..5 {
        tick();
    }
    let (n, ()) = allocations_in(|| {
        for _ in 0..20 {
            tick();
        }
    });
    assert_eq!(n, 0, "{n} allocations in 20 P commands");
}

#[test]
fn decoding_into_a_reply_of_the_same_shape_allocates_nothing() {
    let reply = Reply {
        serial: 3,
        reserved: 0,
        hresult: Hresult::S_OK,
        args: vec![Variant::VariantArray(vec![
            Variant::I4(42),
            Variant::R8Array(vec![1.5; 15]),
            Variant::Bstr("slvMove".into()),
        ])],
    };
    let mut bytes = Vec::new();
    codec::encode_reply(&reply, &mut bytes).unwrap();
    let mut into = Reply {
        serial: 0,
        reserved: 0,
        hresult: Hresult::S_OK,
        args: Vec::new(),
    };
    codec::decode_reply_into(&bytes, &mut into).unwrap();
    assert_eq!(into, reply);
    let (n, decoded) = allocations_in(|| codec::decode_reply_into(&bytes, &mut into));
    assert!(matches!(decoded, Ok(Decoded::Complete { .. })));
    assert_eq!(n, 0);
    assert_eq!(into, reply);
    // The allocating decoder, for contrast, allocates every time.
    let (n, _) = allocations_in(|| codec::decode_reply(&bytes));
    assert!(n > 0);
}

//! The simulator's socket transport: several TCP clients at once, frame and
//! idle timeouts per connection, error replies to malformed frames, the
//! client limit. A misbehaving client never holds up a good one.

use std::io::{Read, Write};
use std::net::{TcpStream, UdpSocket};
use std::time::{Duration, Instant};

use hqp::bcap::codec::{self, Decoded};
use hqp::bcap::sim::{SimController, SimSettings};
use hqp::bcap::{
    Client, ClientSettings, ControllerSettings, FuncId, Hresult, Request, SessionSettings,
    SlaveMode, SlaveSession, Variant,
};

const FRAME_TIMEOUT: Duration = Duration::from_millis(300);
/// Slack for a loaded machine.
const SLACK: Duration = Duration::from_secs(2);

fn sim() -> SimController {
    SimController::start(
        "127.0.0.1:0".parse().unwrap(),
        SimSettings {
            frame_timeout: FRAME_TIMEOUT,
            ..SimSettings::default()
        },
    )
    .unwrap()
}

/// Streams `n` 0x202 targets (a J1 ramp) on a fresh TCP client and
/// returns the slowest command.
fn stream_sync_wait(sim: &SimController, n: usize) -> Duration {
    let mut client = Client::connect_tcp(sim.tcp_addr(), ClientSettings::default()).unwrap();
    let (_, robot) = client.open(&ControllerSettings::default()).unwrap();
    let settings = SessionSettings {
        command_timeout: Duration::from_millis(500),
        ..SessionSettings::vs050(SlaveMode::SyncWait)
    };
    let mut session = SlaveSession::start(&mut client, robot, settings).unwrap();
    let mut q = session.measured().to_vec();
    let mut slowest = Duration::ZERO;
    for _ in 0..n {
        q[0] += 0.01;
        let t0 = Instant::now();
        let measured = session.command(&q).unwrap();
        assert!((measured[0] - q[0]).abs() < 1e-9);
        slowest = slowest.max(t0.elapsed());
    }
    session.finish().unwrap();
    slowest
}

/// Waits until the peer closes `s`; returns how long that took.
fn time_to_close(s: &mut TcpStream) -> Duration {
    let t0 = Instant::now();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut buf = [0u8; 64];
    loop {
        match s.read(&mut buf) {
            Ok(0) | Err(_) => return t0.elapsed(),
            Ok(_) => {}
        }
    }
}

fn request_bytes(serial: u16, func: FuncId, args: Vec<Variant>) -> Vec<u8> {
    let mut buf = Vec::new();
    let req = Request {
        serial,
        reserved: 0,
        func,
        args,
    };
    codec::encode_request(&req, &mut buf).unwrap();
    buf
}

#[test]
fn half_sent_frame_from_one_client_does_not_hold_up_another() {
    let sim = sim();
    let mut stalled = TcpStream::connect(sim.tcp_addr()).unwrap();
    let frame = request_bytes(1, FuncId::ServiceStart, vec![Variant::Bstr("x".into())]);
    stalled.write_all(&frame[..10]).unwrap();
    let t0 = Instant::now();
    let watcher = std::thread::spawn(move || time_to_close(&mut stalled));
    // 60 targets at one per 8 ms cycle: about 0.5 s, longer than the stall.
    let slowest = stream_sync_wait(&sim, 60);
    let streamed = t0.elapsed();
    println!("good client: 60 targets in {streamed:?}, slowest {slowest:?}");
    assert!(slowest < Duration::from_millis(200), "slowest {slowest:?}");
    let closed_after = watcher.join().unwrap();
    println!("half frame: closed {closed_after:?} after its first bytes");
    assert!(closed_after >= FRAME_TIMEOUT && closed_after < FRAME_TIMEOUT + SLACK);
    assert_eq!(sim.status().timed_out_connections, 1);
}

#[test]
fn oversized_length_fields_are_refused_without_blocking_others() {
    let sim = sim();
    // 1 MiB (the cap) announced, 30 bytes sent: waits for the frame
    // timeout, alone.
    let mut big = TcpStream::connect(sim.tcp_addr()).unwrap();
    let mut bytes = vec![codec::SOH];
    bytes.extend_from_slice(&(1u32 << 20).to_le_bytes());
    bytes.extend_from_slice(&[0u8; 25]);
    big.write_all(&bytes).unwrap();
    // Above the cap: closed at once.
    let mut huge = TcpStream::connect(sim.tcp_addr()).unwrap();
    let mut bytes = vec![codec::SOH];
    bytes.extend_from_slice(&u32::MAX.to_le_bytes());
    bytes.extend_from_slice(&[0u8; 25]);
    huge.write_all(&bytes).unwrap();
    let huge_closed = time_to_close(&mut huge);
    println!("length u32::MAX: closed after {huge_closed:?}");
    assert!(huge_closed < FRAME_TIMEOUT, "{huge_closed:?}");
    let t0 = Instant::now();
    let slowest = stream_sync_wait(&sim, 10);
    assert!(slowest < Duration::from_millis(200), "slowest {slowest:?}");
    let big_closed = t0.elapsed() + time_to_close(&mut big);
    println!("length 1 MiB + 30 bytes: closed after {big_closed:?}");
    assert!(big_closed < FRAME_TIMEOUT + SLACK);
    let status = sim.status();
    assert_eq!(status.malformed_frames, 1);
    assert_eq!(status.timed_out_connections, 1);
}

fn read_reply(s: &mut TcpStream, buf: &mut Vec<u8>) -> hqp::bcap::Reply {
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut chunk = [0u8; 512];
    loop {
        if let Decoded::Complete { message, consumed } = codec::decode_reply(buf).unwrap() {
            buf.drain(..consumed);
            return message;
        }
        let n = s.read(&mut chunk).unwrap();
        assert!(n > 0, "closed");
        buf.extend_from_slice(&chunk[..n]);
    }
}

#[test]
fn malformed_frame_body_gets_an_error_reply_and_the_connection_goes_on() {
    let sim = sim();
    let mut s = TcpStream::connect(sim.tcp_addr()).unwrap();
    let mut rx = Vec::new();
    // A sound envelope with an unknown VARIANT type inside.
    let mut bad = request_bytes(7, FuncId::ServiceStart, vec![Variant::Bstr(String::new())]);
    bad[19] = 0x77;
    s.write_all(&bad).unwrap();
    let reply = read_reply(&mut s, &mut rx);
    assert_eq!((reply.serial, reply.hresult), (7, Hresult::E_INVALIDPACKET));
    // An unknown function id: E_INVALIDARG.
    let mut unknown = request_bytes(8, FuncId::ServiceStop, vec![]);
    unknown[9..13].copy_from_slice(&999i32.to_le_bytes());
    s.write_all(&unknown).unwrap();
    let reply = read_reply(&mut s, &mut rx);
    assert_eq!((reply.serial, reply.hresult), (8, Hresult::E_INVALIDARG));
    // The same connection still works.
    s.write_all(&request_bytes(9, FuncId::ServiceStop, vec![]))
        .unwrap();
    let reply = read_reply(&mut s, &mut rx);
    assert_eq!((reply.serial, reply.hresult), (9, Hresult::S_OK));
    // A broken envelope (no EOT) closes it: the stream is out of step.
    let mut broken = request_bytes(10, FuncId::ServiceStop, vec![]);
    *broken.last_mut().unwrap() = 0x00;
    s.write_all(&broken).unwrap();
    assert!(time_to_close(&mut s) < SLACK);
    assert_eq!(sim.status().malformed_frames, 3);

    // UDP: the same malformed body is answered too.
    let udp = UdpSocket::bind("127.0.0.1:0").unwrap();
    udp.connect(sim.udp_addr()).unwrap();
    udp.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    bad[5..7].copy_from_slice(&11u16.to_le_bytes());
    udp.send(&bad).unwrap();
    let mut buf = [0u8; 512];
    let n = udp.recv(&mut buf).unwrap();
    let Decoded::Complete { message, .. } = codec::decode_reply(&buf[..n]).unwrap() else {
        panic!("partial")
    };
    assert_eq!(
        (message.serial, message.hresult),
        (11, Hresult::E_INVALIDPACKET)
    );
}

#[test]
fn twenty_tcp_clients_are_served_at_once_and_the_twenty_first_is_closed() {
    let sim = sim();
    let mut clients: Vec<Client> = (0..20)
        .map(|_| Client::connect_tcp(sim.tcp_addr(), ClientSettings::default()).unwrap())
        .collect();
    for c in &mut clients {
        c.service_start("").unwrap();
    }
    assert_eq!(sim.tcp_clients(), 20);
    let mut extra = TcpStream::connect(sim.tcp_addr()).unwrap();
    assert!(time_to_close(&mut extra) < SLACK, "over the limit: closed");
    // Every one of the twenty still answers, in any order.
    for c in clients.iter_mut().rev() {
        let value = c
            .call(FuncId::ServiceStop, &[])
            .expect("served while 19 others are open");
        assert_eq!(value.hresult, Hresult::S_OK);
    }
    drop(clients);
    let t0 = Instant::now();
    while sim.tcp_clients() > 0 && t0.elapsed() < SLACK {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(sim.tcp_clients(), 0, "each connection cleaned up");
    let mut again = Client::connect_tcp(sim.tcp_addr(), ClientSettings::default()).unwrap();
    again.service_start("").unwrap();
}

#[test]
fn idle_connections_are_closed_after_the_idle_timeout() {
    let sim = SimController::start(
        "127.0.0.1:0".parse().unwrap(),
        SimSettings {
            idle_timeout: Duration::from_millis(300),
            ..SimSettings::default()
        },
    )
    .unwrap();
    let mut client = Client::connect_tcp(sim.tcp_addr(), ClientSettings::default()).unwrap();
    client.service_start("").unwrap();
    let mut raw = TcpStream::connect(sim.tcp_addr()).unwrap();
    let closed = time_to_close(&mut raw);
    println!("idle connection closed after {closed:?}");
    assert!(closed >= Duration::from_millis(300) && closed < Duration::from_millis(300) + SLACK);
    // The client went idle before the raw connection did. Its connection
    // thread may wake a little later than the raw one's under load, so wait
    // (bounded) until the simulator has timed out both, then the client says
    // so on its next call.
    let start = std::time::Instant::now();
    while sim.status().timed_out_connections < 2 && start.elapsed() < SLACK {
        std::thread::sleep(Duration::from_millis(2));
    }
    assert_eq!(sim.status().timed_out_connections, 2);
    assert!(client.service_stop().is_err());
    assert!(!client.is_connected());
}

#[test]
fn a_held_udp_reply_does_not_hold_up_another_peer() {
    let sim = sim();
    let addr = sim.udp_addr();
    // Peer A streams 0x202 over UDP: each of its replies is held until the
    // next 8 ms cycle.
    let streamer = std::thread::spawn(move || {
        let mut client = Client::connect_udp(addr, ClientSettings::default()).unwrap();
        let (_, robot) = client.open(&ControllerSettings::default()).unwrap();
        let settings = SessionSettings {
            command_timeout: Duration::from_millis(500),
            ..SessionSettings::vs050(SlaveMode::SyncWait)
        };
        let mut session = SlaveSession::start(&mut client, robot, settings).unwrap();
        let mut q = session.measured().to_vec();
        for _ in 0..50 {
            q[0] += 0.01;
            session.command(&q).unwrap();
        }
        session.finish().unwrap();
    });
    // Peer B meanwhile: its calls are answered at once, not at A's cycles.
    let mut b = Client::connect_udp(addr, ClientSettings::default()).unwrap();
    let (_, robot) = b.open(&ControllerSettings::default()).unwrap();
    let mut rtts = Vec::new();
    for _ in 0..40 {
        let t0 = Instant::now();
        b.robot_execute(robot, "CurJnt", Variant::Empty).unwrap();
        rtts.push(t0.elapsed());
        std::thread::sleep(Duration::from_millis(3));
    }
    streamer.join().unwrap();
    rtts.sort();
    let median = rtts[rtts.len() / 2];
    println!(
        "peer B round trip while A's 0x202 replies are held: median {median:?}, max {:?}",
        rtts[rtts.len() - 1]
    );
    // Waiting for A's cycles would make it about 4 ms.
    assert!(median < Duration::from_millis(2), "median {median:?}");
}

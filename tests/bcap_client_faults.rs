//! The client against misbehaving servers (raw sockets the test controls):
//! each fault gives its own error within the timeout and leaves the client
//! usable or cleanly closed.

mod bcap_common;

use std::io::Write;
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use bcap_common::{fake_tcp, fake_udp, read_request, recv_request, reply_bytes, wait_for_close};
use hqp::bcap::{
    BcapError, Client, ClientSettings, DecodeError, FuncId, Hresult, LinkError, Operation, Variant,
};

const TIMEOUT: Duration = Duration::from_millis(200);
/// Slack for a loaded machine on top of a timeout.
const SLACK: Duration = Duration::from_secs(2);

fn settings() -> ClientSettings {
    ClientSettings {
        receive_timeout: TIMEOUT,
        udp_attempts: 2,
        ..ClientSettings::default()
    }
}

fn tcp_client(addr: SocketAddr) -> Client {
    Client::connect_tcp(addr, settings()).unwrap()
}

fn link(err: BcapError) -> LinkError {
    match err {
        BcapError::Link(e) => e,
        other => panic!("expected a link error, got {other:?}"),
    }
}

/// Reads one request and answers it with `S_OK` and `value`.
fn answer(stream: &mut TcpStream, buf: &mut Vec<u8>) -> Option<u16> {
    let req = read_request(stream, buf)?;
    let bytes = reply_bytes(req.serial, Hresult::S_OK, vec![]);
    stream.write_all(&bytes).ok()?;
    Some(req.serial)
}

// ------------------------------------------------------------------ TCP

#[test]
fn tcp_wrong_serial_is_reported_and_the_client_stays_usable() {
    let (addr, server) = fake_tcp(|mut s| {
        let mut buf = Vec::new();
        let req = read_request(&mut s, &mut buf).unwrap();
        let bogus = req.serial.wrapping_add(5000);
        s.write_all(&reply_bytes(bogus, Hresult::S_OK, vec![]))
            .unwrap();
        answer(&mut s, &mut buf);
    });
    let mut client = tcp_client(addr);
    let err = link(client.service_stop().unwrap_err());
    assert_eq!(
        err,
        LinkError::UnexpectedSerial {
            expected: 1,
            received: 5001
        }
    );
    assert!(client.is_connected());
    client.service_stop().unwrap();
    server.join().unwrap();
}

#[test]
fn tcp_stale_reply_is_dropped() {
    let (addr, server) = fake_tcp(|mut s| {
        let mut buf = Vec::new();
        answer(&mut s, &mut buf);
        let req = read_request(&mut s, &mut buf).unwrap();
        // A late answer to the previous call, then the real one.
        let mut bytes = reply_bytes(req.serial - 1, Hresult::S_OK, vec![]);
        bytes.extend(reply_bytes(req.serial, Hresult::S_OK, vec![Variant::I4(7)]));
        s.write_all(&bytes).unwrap();
    });
    let mut client = tcp_client(addr);
    client.service_stop().unwrap();
    let reply = client.call(FuncId::ControllerConnect, &[]).unwrap();
    assert_eq!(reply.value(), Some(&Variant::I4(7)));
    server.join().unwrap();
}

#[test]
fn tcp_truncated_frame_times_out_and_closes_the_client() {
    let (addr, server) = fake_tcp(|mut s| {
        let mut buf = Vec::new();
        let req = read_request(&mut s, &mut buf).unwrap();
        let bytes = reply_bytes(req.serial, Hresult::S_OK, vec![Variant::I4(1)]);
        s.write_all(&bytes[..10]).unwrap();
        wait_for_close(&mut s);
    });
    let mut client = tcp_client(addr);
    let t0 = Instant::now();
    let err = link(client.service_stop().unwrap_err());
    assert!(t0.elapsed() < TIMEOUT + SLACK);
    assert_eq!(
        err,
        LinkError::TruncatedFrame {
            buffered: 10,
            needed: 20
        }
    );
    assert!(!client.is_connected());
    assert_eq!(
        link(client.service_stop().unwrap_err()),
        LinkError::NotConnected
    );
    server.join().unwrap();
}

#[test]
fn tcp_frame_with_missing_argument_is_a_decode_error() {
    let (addr, server) = fake_tcp(|mut s| {
        let mut buf = Vec::new();
        let req = read_request(&mut s, &mut buf).unwrap();
        let mut bytes = reply_bytes(req.serial, Hresult::S_OK, vec![]);
        bytes[13] = 1; // argc 1, but nothing follows
        s.write_all(&bytes).unwrap();
        wait_for_close(&mut s);
    });
    let mut client = tcp_client(addr);
    let err = link(client.service_stop().unwrap_err());
    assert_eq!(
        err,
        LinkError::Decode(DecodeError::ArgumentTruncated {
            index: 0,
            needed: 4,
            available: 0
        })
    );
    assert!(!client.is_connected());
    server.join().unwrap();
}

#[test]
fn tcp_oversized_length_field_is_rejected_at_once() {
    let (addr, server) = fake_tcp(|mut s| {
        let mut buf = Vec::new();
        read_request(&mut s, &mut buf).unwrap();
        let mut bytes = vec![0x01];
        bytes.extend_from_slice(&0x7FFF_FFFFu32.to_le_bytes());
        bytes.extend_from_slice(&[0; 11]);
        s.write_all(&bytes).unwrap();
        wait_for_close(&mut s);
    });
    let mut client = tcp_client(addr);
    let t0 = Instant::now();
    let err = link(client.service_stop().unwrap_err());
    assert!(
        t0.elapsed() < TIMEOUT,
        "rejected without waiting for the bytes"
    );
    assert!(matches!(
        err,
        LinkError::Decode(DecodeError::FrameTooLong {
            len: 0x7FFF_FFFF,
            ..
        })
    ));
    assert!(!client.is_connected());
    server.join().unwrap();
}

#[test]
fn tcp_server_closing_mid_stream_closes_the_client() {
    let (addr, server) = fake_tcp(|mut s| {
        let mut buf = Vec::new();
        let req = read_request(&mut s, &mut buf).unwrap();
        let bytes = reply_bytes(req.serial, Hresult::S_OK, vec![]);
        s.write_all(&bytes[..8]).unwrap();
        // Dropping `s` closes the connection mid-frame.
    });
    let mut client = tcp_client(addr);
    let err = link(client.service_stop().unwrap_err());
    assert_eq!(err, LinkError::Closed { buffered: 8 });
    assert!(!client.is_connected());
    server.join().unwrap();
}

#[test]
fn tcp_server_that_never_answers_times_out_and_the_client_stays_usable() {
    let (addr, server) = fake_tcp(|mut s| {
        let mut buf = Vec::new();
        read_request(&mut s, &mut buf).unwrap(); // ignored
        answer(&mut s, &mut buf)
    });
    let mut client = tcp_client(addr);
    let t0 = Instant::now();
    let err = link(client.service_stop().unwrap_err());
    let elapsed = t0.elapsed();
    assert_eq!(
        err,
        LinkError::Timeout {
            op: Operation::Receive,
            after: TIMEOUT
        }
    );
    assert!(
        elapsed >= TIMEOUT && elapsed < TIMEOUT + SLACK,
        "{elapsed:?}"
    );
    assert!(client.is_connected());
    client.service_stop().unwrap();
    assert_eq!(server.join().unwrap(), Some(2));
}

#[test]
fn tcp_connect_to_a_closed_port_fails_fast() {
    let addr = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap()
    };
    let err = link(Client::connect_tcp(addr, settings()).unwrap_err());
    assert!(
        matches!(
            err,
            LinkError::Io {
                op: Operation::Connect,
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn failure_hresult_without_value_is_the_controller_error() {
    let (addr, server) = fake_tcp(|mut s| {
        let mut buf = Vec::new();
        let req = read_request(&mut s, &mut buf).unwrap();
        s.write_all(&reply_bytes(
            req.serial,
            Hresult::E_BUF_FULL,
            vec![Variant::Empty],
        ))
        .unwrap();
        answer(&mut s, &mut buf);
    });
    let mut client = tcp_client(addr);
    let err = client
        .robot_execute(hqp::bcap::RobotHandle(2), "slvMove", Variant::Empty)
        .unwrap_err();
    assert_eq!(
        err,
        BcapError::Controller {
            func: FuncId::RobotExecute,
            hresult: Hresult::E_BUF_FULL
        }
    );
    client.service_stop().unwrap();
    server.join().unwrap();
}

// ------------------------------------------------------------------ UDP

fn udp_client(addr: SocketAddr) -> Client {
    Client::connect_udp(addr, settings()).unwrap()
}

#[test]
fn udp_silent_server_gets_retries_with_new_serial_and_same_reserved() {
    let (addr, server) = fake_udp(|s| {
        let (a, bytes_a, _) = recv_request(&s);
        let (b, bytes_b, _) = recv_request(&s);
        (a, b, bytes_a, bytes_b)
    });
    let mut client = udp_client(addr);
    let t0 = Instant::now();
    let err = link(client.service_start("").unwrap_err());
    let elapsed = t0.elapsed();
    assert_eq!(
        err,
        LinkError::Timeout {
            op: Operation::Receive,
            after: TIMEOUT * 2
        }
    );
    assert!(
        elapsed >= TIMEOUT * 2 && elapsed < TIMEOUT * 2 + SLACK,
        "{elapsed:?}"
    );
    assert!(client.is_connected());
    let (a, b, bytes_a, bytes_b) = server.join().unwrap();
    assert_eq!((a.serial, a.reserved), (1, 1));
    assert_eq!((b.serial, b.reserved), (2, 1));
    assert_eq!(bytes_a[..5], bytes_b[..5]);
    assert_eq!(bytes_a[7..], bytes_b[7..]);
}

#[test]
fn udp_retry_succeeds_when_the_first_datagram_is_lost() {
    let (addr, server) = fake_udp(|s| {
        recv_request(&s); // "lost"
        let (req, _, from) = recv_request(&s);
        let reply = reply_bytes(req.serial, Hresult::S_OK, vec![Variant::I4(1)]);
        s.send_to(&reply, from).unwrap();
    });
    let mut client = udp_client(addr);
    let reply = client.call(FuncId::ControllerConnect, &[]).unwrap();
    assert_eq!(reply.serial, 2);
    server.join().unwrap();
}

/// A UDP server answering the first request with `bytes(serial)`, then the
/// second one properly.
fn udp_fault(bytes: fn(u16) -> Vec<u8>) -> (LinkError, Client) {
    let (addr, server) = fake_udp(move |s| {
        let (req, _, from) = recv_request(&s);
        s.send_to(&bytes(req.serial), from).unwrap();
        let (req, _, from) = recv_request(&s);
        s.send_to(&reply_bytes(req.serial, Hresult::S_OK, vec![]), from)
            .unwrap();
    });
    let mut client = udp_client(addr);
    let t0 = Instant::now();
    let err = link(client.service_stop().unwrap_err());
    assert!(t0.elapsed() < TIMEOUT + SLACK);
    client.service_stop().unwrap(); // still usable
    server.join().unwrap();
    (err, client)
}

#[test]
fn udp_wrong_serial_is_reported() {
    let (err, _) = udp_fault(|serial| reply_bytes(serial + 3000, Hresult::S_OK, vec![]));
    assert_eq!(
        err,
        LinkError::UnexpectedSerial {
            expected: 1,
            received: 3001
        }
    );
}

#[test]
fn udp_truncated_datagram_is_reported() {
    let (err, _) =
        udp_fault(|serial| reply_bytes(serial, Hresult::S_OK, vec![Variant::I4(1)])[..12].to_vec());
    assert_eq!(
        err,
        LinkError::DatagramSize {
            received: 12,
            declared: 30
        }
    );
}

#[test]
fn udp_oversized_length_field_is_reported() {
    let (err, _) = udp_fault(|_| {
        let mut b = vec![0x01];
        b.extend_from_slice(&u32::MAX.to_le_bytes());
        b.extend_from_slice(&[0; 11]);
        b
    });
    assert!(matches!(
        err,
        LinkError::Decode(DecodeError::FrameTooLong { .. })
    ));
}

#[test]
fn udp_request_above_503_bytes_is_refused_before_sending() {
    let (addr, _server) = fake_udp(|_s| ());
    let mut client = udp_client(addr);
    let long = "x".repeat(300);
    let err = link(client.service_start(&long).unwrap_err());
    assert!(matches!(err, LinkError::DatagramTooLong { max: 503, .. }));
}

/// Endless `S_EXECUTING` heartbeats keep a call alive up to
/// `max_call_duration`; the error then says how long the call waited (the
/// call limit), not the receive timeout each heartbeat restarted.
#[test]
fn endless_heartbeats_time_out_at_the_call_limit_and_say_so() {
    let max_call = Duration::from_secs(1);
    let (addr, server) = fake_tcp(|mut s| {
        let mut buf = Vec::new();
        let req = read_request(&mut s, &mut buf).unwrap();
        let start = Instant::now();
        // Heartbeats every 150 ms until the client gives up (bounded): the
        // one at 900 ms moves the receive deadline to the call limit
        // (1000 ms, before 900 + 200), and the next comes after it, so the
        // call ends by the receive wait running into the call limit.
        while start.elapsed() < Duration::from_secs(20) {
            let beat = reply_bytes(req.serial, Hresult::S_EXECUTING, vec![]);
            if s.write_all(&beat).is_err() {
                break;
            }
            std::thread::sleep(Duration::from_millis(150));
        }
    });
    let mut client = Client::connect_tcp(
        addr,
        ClientSettings {
            receive_timeout: TIMEOUT,
            max_call_duration: max_call,
            ..ClientSettings::default()
        },
    )
    .unwrap();
    let started = Instant::now();
    let err = link(client.service_stop().unwrap_err());
    let waited = started.elapsed();
    match err {
        LinkError::Timeout {
            op: Operation::Receive,
            after,
        } => {
            assert!(
                after >= max_call && after <= waited,
                "reported {after:?}, waited {waited:?}, call limit {max_call:?}"
            );
            // Not the 200 ms receive timeout each heartbeat restarted.
            assert!(!err.to_string().contains("200ms"), "{err}");
        }
        other => panic!("expected a receive timeout, got {other:?}"),
    }
    client.close();
    server.join().unwrap();
}

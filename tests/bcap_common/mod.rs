//! Shared helpers for the b-CAP integration tests: a tiny JSON reader for the
//! vector fixture, hex, proptest strategies and one-shot fake servers.
#![allow(dead_code)]

use std::io::Read;
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::thread::{self, JoinHandle};

use hqp::bcap::codec::{self, Decoded};
use hqp::bcap::{FuncId, Request, Variant};
use proptest::prelude::*;

// ------------------------------------------------------------------ JSON

/// A parsed JSON value (objects keep their key order).
#[derive(Debug, Clone, PartialEq)]
pub enum Json {
    Null,
    Bool(bool),
    Num(f64),
    Str(String),
    Arr(Vec<Json>),
    Obj(Vec<(String, Json)>),
}

impl Json {
    pub fn get(&self, key: &str) -> &Json {
        match self {
            Json::Obj(fields) => fields
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v)
                .unwrap_or_else(|| panic!("no key {key}")),
            _ => panic!("not an object"),
        }
    }
    pub fn str(&self) -> &str {
        match self {
            Json::Str(s) => s,
            other => panic!("not a string: {other:?}"),
        }
    }
    pub fn num(&self) -> f64 {
        match self {
            Json::Num(n) => *n,
            other => panic!("not a number: {other:?}"),
        }
    }
    pub fn arr(&self) -> &[Json] {
        match self {
            Json::Arr(a) => a,
            other => panic!("not an array: {other:?}"),
        }
    }
}

/// Parses a whole JSON document (enough of RFC 8259 for the fixture).
pub fn parse_json(text: &str) -> Json {
    let mut p = JsonParser {
        s: text.as_bytes(),
        i: 0,
    };
    let v = p.value();
    p.ws();
    assert_eq!(p.i, p.s.len(), "trailing JSON");
    v
}

struct JsonParser<'a> {
    s: &'a [u8],
    i: usize,
}

impl JsonParser<'_> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }
    fn eat(&mut self, c: u8) {
        self.ws();
        assert_eq!(self.s[self.i], c, "expected {} at {}", c as char, self.i);
        self.i += 1;
    }
    fn value(&mut self) -> Json {
        self.ws();
        match self.s[self.i] {
            b'{' => {
                self.i += 1;
                let mut fields = Vec::new();
                self.ws();
                if self.s[self.i] == b'}' {
                    self.i += 1;
                    return Json::Obj(fields);
                }
                loop {
                    self.ws();
                    let k = self.string();
                    self.eat(b':');
                    fields.push((k, self.value()));
                    self.ws();
                    self.i += 1;
                    if self.s[self.i - 1] == b'}' {
                        return Json::Obj(fields);
                    }
                }
            }
            b'[' => {
                self.i += 1;
                let mut items = Vec::new();
                self.ws();
                if self.s[self.i] == b']' {
                    self.i += 1;
                    return Json::Arr(items);
                }
                loop {
                    items.push(self.value());
                    self.ws();
                    self.i += 1;
                    if self.s[self.i - 1] == b']' {
                        return Json::Arr(items);
                    }
                }
            }
            b'"' => Json::Str(self.string()),
            b't' => self.word("true", Json::Bool(true)),
            b'f' => self.word("false", Json::Bool(false)),
            b'n' => self.word("null", Json::Null),
            _ => {
                let start = self.i;
                while self.i < self.s.len() && b"+-.eE0123456789".contains(&self.s[self.i]) {
                    self.i += 1;
                }
                let text = std::str::from_utf8(&self.s[start..self.i]).unwrap();
                Json::Num(text.parse().unwrap())
            }
        }
    }
    fn word(&mut self, w: &str, v: Json) -> Json {
        assert!(self.s[self.i..].starts_with(w.as_bytes()));
        self.i += w.len();
        v
    }
    fn string(&mut self) -> String {
        assert_eq!(self.s[self.i], b'"');
        self.i += 1;
        let mut units: Vec<u16> = Vec::new();
        let mut out = String::new();
        loop {
            let c = self.s[self.i];
            self.i += 1;
            match c {
                b'"' => return out,
                b'\\' => {
                    let e = self.s[self.i];
                    self.i += 1;
                    let ch = match e {
                        b'n' => '\n',
                        b't' => '\t',
                        b'r' => '\r',
                        b'b' => '\u{8}',
                        b'f' => '\u{c}',
                        b'u' => {
                            let hex = std::str::from_utf8(&self.s[self.i..self.i + 4]).unwrap();
                            self.i += 4;
                            units.clear();
                            units.push(u16::from_str_radix(hex, 16).unwrap());
                            if (0xD800..0xDC00).contains(&units[0]) {
                                let hex =
                                    std::str::from_utf8(&self.s[self.i + 2..self.i + 6]).unwrap();
                                self.i += 6;
                                units.push(u16::from_str_radix(hex, 16).unwrap());
                            }
                            out.push_str(&String::from_utf16(&units).unwrap());
                            continue;
                        }
                        other => other as char,
                    };
                    out.push(ch);
                }
                _ => {
                    // Re-read multi-byte UTF-8 sequences whole.
                    let start = self.i - 1;
                    let len = match c {
                        0x00..=0x7F => 1,
                        0xC0..=0xDF => 2,
                        0xE0..=0xEF => 3,
                        _ => 4,
                    };
                    self.i = start + len;
                    out.push_str(std::str::from_utf8(&self.s[start..self.i]).unwrap());
                }
            }
        }
    }
}

// ------------------------------------------------------------------ bytes

pub fn hex(s: &str) -> Vec<u8> {
    assert_eq!(s.len() % 2, 0);
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

pub fn fixture() -> Json {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/bcap-vectors.json"
    );
    parse_json(&std::fs::read_to_string(path).unwrap())
}

// ------------------------------------------------------------------ proptest

fn leaf() -> impl Strategy<Value = Variant> {
    use proptest::collection::vec;
    let n = 0..6usize;
    prop_oneof![
        Just(Variant::Empty),
        Just(Variant::Null),
        any::<i16>().prop_map(Variant::I2),
        any::<i32>().prop_map(Variant::I4),
        any::<f32>().prop_map(Variant::R4),
        any::<f64>().prop_map(Variant::R8),
        any::<i64>().prop_map(Variant::Cy),
        any::<f64>().prop_map(Variant::Date),
        ".{0,12}".prop_map(Variant::Bstr),
        any::<i32>().prop_map(Variant::Error),
        any::<bool>().prop_map(Variant::Bool),
        any::<u8>().prop_map(Variant::Ui1),
        any::<u16>().prop_map(Variant::Ui2),
        any::<u32>().prop_map(Variant::Ui4),
        any::<i64>().prop_map(Variant::I8),
        any::<u64>().prop_map(Variant::Ui8),
        vec(any::<i16>(), n.clone()).prop_map(Variant::I2Array),
        vec(any::<i32>(), n.clone()).prop_map(Variant::I4Array),
        vec(any::<f32>(), n.clone()).prop_map(Variant::R4Array),
        vec(any::<f64>(), n.clone()).prop_map(Variant::R8Array),
        vec(any::<i64>(), n.clone()).prop_map(Variant::CyArray),
        vec(any::<f64>(), n.clone()).prop_map(Variant::DateArray),
        vec(".{0,6}", n.clone()).prop_map(Variant::BstrArray),
        vec(any::<i32>(), n.clone()).prop_map(Variant::ErrorArray),
        vec(any::<bool>(), n.clone()).prop_map(Variant::BoolArray),
        vec(any::<u8>(), n.clone()).prop_map(Variant::Ui1Array),
        vec(any::<u16>(), n.clone()).prop_map(Variant::Ui2Array),
        vec(any::<u32>(), n.clone()).prop_map(Variant::Ui4Array),
        vec(any::<i64>(), n.clone()).prop_map(Variant::I8Array),
        vec(any::<u64>(), n).prop_map(Variant::Ui8Array),
    ]
}

/// Arbitrary VARIANT trees, VARIANT arrays nested up to 4 deep.
pub fn variant() -> impl Strategy<Value = Variant> {
    leaf().prop_recursive(4, 48, 6, |inner| {
        proptest::collection::vec(inner, 0..6).prop_map(Variant::VariantArray)
    })
}

pub fn func_id() -> impl Strategy<Value = FuncId> {
    (1i32..=137).prop_map(|id| FuncId::from_i32(id).expect("ids 1..=137 exist"))
}

pub fn request() -> impl Strategy<Value = Request> {
    (
        any::<u16>(),
        any::<u16>(),
        func_id(),
        proptest::collection::vec(variant(), 0..4),
    )
        .prop_map(|(serial, reserved, func, args)| Request {
            serial,
            reserved,
            func,
            args,
        })
}

// ------------------------------------------------------------------ fake servers

/// Accepts one TCP connection on 127.0.0.1:0 and runs `script` on it.
pub fn fake_tcp<T: Send + 'static>(
    script: impl FnOnce(TcpStream) -> T + Send + 'static,
) -> (SocketAddr, JoinHandle<T>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let handle = thread::spawn(move || {
        let (stream, _) = listener.accept().unwrap();
        script(stream)
    });
    (addr, handle)
}

/// A UDP socket on 127.0.0.1:0 running `script` in a thread.
pub fn fake_udp<T: Send + 'static>(
    script: impl FnOnce(UdpSocket) -> T + Send + 'static,
) -> (SocketAddr, JoinHandle<T>) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = socket.local_addr().unwrap();
    (addr, thread::spawn(move || script(socket)))
}

/// Reads exactly one request frame from a stream (None if the peer closed).
pub fn read_request(stream: &mut TcpStream, buf: &mut Vec<u8>) -> Option<Request> {
    let mut chunk = [0u8; 1024];
    loop {
        if let Decoded::Complete { message, consumed } = codec::decode_request(buf).unwrap() {
            buf.drain(..consumed);
            return Some(message);
        }
        let n = stream.read(&mut chunk).ok()?;
        if n == 0 {
            return None;
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// Blocks until the peer closes the stream.
pub fn wait_for_close(stream: &mut TcpStream) {
    let mut chunk = [0u8; 256];
    while matches!(stream.read(&mut chunk), Ok(n) if n > 0) {}
}

/// Receives one request datagram.
pub fn recv_request(socket: &UdpSocket) -> (Request, Vec<u8>, SocketAddr) {
    let mut buf = [0u8; 2048];
    let (n, from) = socket.recv_from(&mut buf).unwrap();
    match codec::decode_request(&buf[..n]).unwrap() {
        Decoded::Complete { message, .. } => (message, buf[..n].to_vec(), from),
        Decoded::Incomplete { .. } => panic!("partial datagram"),
    }
}

/// Encodes a reply frame.
pub fn reply_bytes(serial: u16, hresult: hqp::bcap::Hresult, args: Vec<Variant>) -> Vec<u8> {
    let mut buf = Vec::new();
    codec::encode_reply(
        &hqp::bcap::Reply {
            serial,
            reserved: 0,
            hresult,
            args,
        },
        &mut buf,
    )
    .unwrap();
    buf
}

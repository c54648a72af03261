//! Sans-IO b-CAP codec: frames and VARIANT bodies to and from bytes.
//!
//! Frame layout (protocol reference, section 2; all little endian):
//!
//! ```text
//! SOH(0x01) | length u32 (whole frame) | serial u16 | reserved u16 | id i32 | argc u16
//!           | argc × (u32 body length, VARIANT body) | EOT(0x04)
//! ```
//!
//! Encoding appends to a caller-owned `Vec<u8>` (clear it to reuse it), so
//! a control loop encodes without allocating once the buffer has grown.
//! Decoding reads from a byte slice and reports either a complete message
//! with the number of bytes consumed, or how many more bytes are needed.
//!
//! The decoder is strict: every frame it accepts re-encodes to the same
//! bytes, and every defect is a distinct [`DecodeError`]. Caps
//! ([`MAX_FRAME_LEN`], [`MAX_ARRAY_LEN`], [`MAX_NESTING_DEPTH`]) are
//! checked before anything is allocated, and no array is allocated with
//! more elements than the frame has bytes to fill.

use super::error::{DecodeError, EncodeError};
use super::message::{Direction, FuncId, Hresult, Message, Reply, Request};
use super::variant::{Variant, vt};

/// Start-of-frame byte.
pub const SOH: u8 = 0x01;
/// End-of-frame byte.
pub const EOT: u8 = 0x04;
/// Bytes before the first argument: SOH, length, serial, reserved, id, argc.
pub const HEADER_LEN: usize = 15;
/// The smallest frame (no arguments) \[bytes\].
pub const MIN_FRAME_LEN: usize = 16;
/// Frame cap for every transport: 1 MiB \[bytes\]. Denso's TCP has no limit;
/// a slave-mode frame is under 200 bytes, so this only stops a hostile or
/// corrupt length field from making us buffer gigabytes.
pub const MAX_FRAME_LEN: usize = 1 << 20;
/// Largest frame one UDP datagram may carry (Denso `dn_udp.h`) \[bytes\].
pub const MAX_UDP_FRAME_LEN: usize = 503;
/// Cap on the element count of any array, including VARIANT arrays.
pub const MAX_ARRAY_LEN: u32 = 65_536;
/// Cap on how deeply VARIANT arrays may nest (a top-level array is depth 1).
pub const MAX_NESTING_DEPTH: u8 = 8;

/// Result of a decode attempt on a possibly partial buffer.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded<T> {
    /// A whole frame was decoded.
    Complete {
        /// The decoded message.
        message: T,
        /// Bytes of input the frame occupied; the next frame starts there.
        consumed: usize,
    },
    /// The input holds the start of a valid frame but not all of it.
    Incomplete {
        /// At least this many more bytes are needed.
        needed: usize,
    },
}

// ---------------------------------------------------------------- encoding

/// Appends a request frame to `buf`. On error `buf` is left as it was.
pub fn encode_request(request: &Request, buf: &mut Vec<u8>) -> Result<(), EncodeError> {
    encode_request_parts(
        request.serial,
        request.reserved,
        request.func,
        &request.args,
        buf,
    )
}

/// Appends a request frame built from borrowed parts, so a caller can keep
/// its arguments between calls and encode without allocating.
pub fn encode_request_parts(
    serial: u16,
    reserved: u16,
    func: FuncId,
    args: &[Variant],
    buf: &mut Vec<u8>,
) -> Result<(), EncodeError> {
    encode_frame(serial, reserved, func.id(), args, buf)
}

/// Appends a reply frame to `buf`. On error `buf` is left as it was.
pub fn encode_reply(reply: &Reply, buf: &mut Vec<u8>) -> Result<(), EncodeError> {
    if reply.args.len() > 1 {
        return Err(EncodeError::TooManyReplyValues {
            count: reply.args.len(),
        });
    }
    encode_frame(
        reply.serial,
        reply.reserved,
        reply.hresult.0,
        &reply.args,
        buf,
    )
}

/// Appends either kind of frame to `buf`.
pub fn encode(message: &Message, buf: &mut Vec<u8>) -> Result<(), EncodeError> {
    match message {
        Message::Request(r) => encode_request(r, buf),
        Message::Reply(r) => encode_reply(r, buf),
    }
}

fn encode_frame(
    serial: u16,
    reserved: u16,
    id: i32,
    args: &[Variant],
    buf: &mut Vec<u8>,
) -> Result<(), EncodeError> {
    let start = buf.len();
    let result = write_frame(serial, reserved, id, args, buf);
    if result.is_err() {
        buf.truncate(start);
    }
    result
}

fn write_frame(
    serial: u16,
    reserved: u16,
    id: i32,
    args: &[Variant],
    buf: &mut Vec<u8>,
) -> Result<(), EncodeError> {
    let argc = u16::try_from(args.len())
        .map_err(|_| EncodeError::TooManyArguments { count: args.len() })?;
    let start = buf.len();
    buf.push(SOH);
    buf.extend_from_slice(&0u32.to_le_bytes()); // patched below
    buf.extend_from_slice(&serial.to_le_bytes());
    buf.extend_from_slice(&reserved.to_le_bytes());
    buf.extend_from_slice(&id.to_le_bytes());
    buf.extend_from_slice(&argc.to_le_bytes());
    for arg in args {
        let prefix_at = buf.len();
        buf.extend_from_slice(&0u32.to_le_bytes()); // patched below
        write_variant(arg, buf, 0)?;
        let body_len = buf.len() - prefix_at - 4;
        check_frame_len(buf.len() - start)?;
        patch_u32(buf, prefix_at, body_len);
    }
    buf.push(EOT);
    let len = buf.len() - start;
    check_frame_len(len)?;
    patch_u32(buf, start + 1, len);
    Ok(())
}

fn check_frame_len(len: usize) -> Result<(), EncodeError> {
    if len > MAX_FRAME_LEN {
        return Err(EncodeError::FrameTooLong {
            len,
            max: MAX_FRAME_LEN,
        });
    }
    Ok(())
}

/// Overwrites 4 bytes at `at`; `value` fits because frames are capped at 1 MiB.
fn patch_u32(buf: &mut [u8], at: usize, value: usize) {
    let bytes = (value as u32).to_le_bytes();
    buf[at..at + 4].copy_from_slice(&bytes);
}

/// A fixed-width element type, encoded little endian.
trait Fixed: Sized + Copy {
    /// Width on the wire \[bytes\].
    const SIZE: usize;
    fn put(self, out: &mut Vec<u8>);
    /// Reads from exactly `SIZE` bytes.
    fn get(bytes: &[u8]) -> Result<Self, DecodeError>;
}

macro_rules! fixed_numbers {
    ($($ty:ty),*) => {$(
        impl Fixed for $ty {
            const SIZE: usize = std::mem::size_of::<$ty>();
            fn put(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn get(bytes: &[u8]) -> Result<Self, DecodeError> {
                let mut raw = [0u8; std::mem::size_of::<$ty>()];
                raw.copy_from_slice(bytes);
                Ok(<$ty>::from_le_bytes(raw))
            }
        }
    )*};
}

fixed_numbers!(u8, i16, u16, i32, u32, i64, u64, f32, f64);

impl Fixed for bool {
    const SIZE: usize = 2;
    fn put(self, out: &mut Vec<u8>) {
        let raw: i16 = if self { -1 } else { 0 };
        out.extend_from_slice(&raw.to_le_bytes());
    }
    fn get(bytes: &[u8]) -> Result<Self, DecodeError> {
        match i16::get(bytes)? {
            0 => Ok(false),
            -1 => Ok(true),
            value => Err(DecodeError::InvalidBool { value }),
        }
    }
}

fn put_scalar<T: Fixed>(value: T, out: &mut Vec<u8>) {
    out.extend_from_slice(&1u32.to_le_bytes());
    value.put(out);
}

fn put_count(count: usize, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    if count > MAX_ARRAY_LEN as usize {
        return Err(EncodeError::ArrayTooLong {
            count,
            max: MAX_ARRAY_LEN,
        });
    }
    out.extend_from_slice(&(count as u32).to_le_bytes());
    Ok(())
}

fn put_array<T: Fixed>(values: &[T], out: &mut Vec<u8>) -> Result<(), EncodeError> {
    put_count(values.len(), out)?;
    for v in values {
        v.put(out);
    }
    Ok(())
}

/// BSTR payload: u32 byte length, then UTF-16LE code units.
fn put_bstr(s: &str, out: &mut Vec<u8>) {
    let len_at = out.len();
    out.extend_from_slice(&0u32.to_le_bytes());
    for unit in s.encode_utf16() {
        out.extend_from_slice(&unit.to_le_bytes());
    }
    let byte_len = out.len() - len_at - 4;
    // A string too long for u32 also exceeds MAX_FRAME_LEN and is rejected
    // by the frame check; saturate so the patch itself cannot overflow.
    let bytes = u32::try_from(byte_len).unwrap_or(u32::MAX).to_le_bytes();
    out[len_at..len_at + 4].copy_from_slice(&bytes);
}

/// Writes a full VARIANT body (vt, count, payload).
fn write_variant(v: &Variant, out: &mut Vec<u8>, depth: u8) -> Result<(), EncodeError> {
    out.extend_from_slice(&v.vt().to_le_bytes());
    match v {
        Variant::Empty | Variant::Null => out.extend_from_slice(&1u32.to_le_bytes()),
        Variant::I2(x) => put_scalar(*x, out),
        Variant::I4(x) | Variant::Error(x) => put_scalar(*x, out),
        Variant::R4(x) => put_scalar(*x, out),
        Variant::R8(x) | Variant::Date(x) => put_scalar(*x, out),
        Variant::Cy(x) | Variant::I8(x) => put_scalar(*x, out),
        Variant::Bool(x) => put_scalar(*x, out),
        Variant::Ui1(x) => put_scalar(*x, out),
        Variant::Ui2(x) => put_scalar(*x, out),
        Variant::Ui4(x) => put_scalar(*x, out),
        Variant::Ui8(x) => put_scalar(*x, out),
        Variant::Bstr(s) => {
            out.extend_from_slice(&1u32.to_le_bytes());
            put_bstr(s, out);
        }
        Variant::I2Array(a) => put_array(a, out)?,
        Variant::I4Array(a) | Variant::ErrorArray(a) => put_array(a, out)?,
        Variant::R4Array(a) => put_array(a, out)?,
        Variant::R8Array(a) | Variant::DateArray(a) => put_array(a, out)?,
        Variant::CyArray(a) | Variant::I8Array(a) => put_array(a, out)?,
        Variant::BoolArray(a) => put_array(a, out)?,
        Variant::Ui1Array(a) => put_array(a, out)?,
        Variant::Ui2Array(a) => put_array(a, out)?,
        Variant::Ui4Array(a) => put_array(a, out)?,
        Variant::Ui8Array(a) => put_array(a, out)?,
        Variant::BstrArray(a) => {
            put_count(a.len(), out)?;
            for s in a {
                put_bstr(s, out);
            }
        }
        Variant::VariantArray(a) => {
            if depth >= MAX_NESTING_DEPTH {
                return Err(EncodeError::NestingTooDeep {
                    max: MAX_NESTING_DEPTH,
                });
            }
            put_count(a.len(), out)?;
            for e in a {
                write_variant(e, out, depth + 1)?;
            }
        }
    }
    Ok(())
}

// ---------------------------------------------------------------- decoding

/// The fixed header fields of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Header {
    serial: u16,
    reserved: u16,
    id: i32,
    argc: u16,
}

/// Decodes one request from the start of `bytes`.
pub fn decode_request(bytes: &[u8]) -> Result<Decoded<Request>, DecodeError> {
    let (frame, header) = match split_frame(bytes)? {
        Split::Frame(frame, header) => (frame, header),
        Split::Incomplete(needed) => return Ok(Decoded::Incomplete { needed }),
    };
    let func = FuncId::from_i32(header.id).ok_or(DecodeError::UnknownFunction {
        id: header.id,
        serial: header.serial,
    })?;
    let args = read_args(frame, header.argc)?;
    let message = Request {
        serial: header.serial,
        reserved: header.reserved,
        func,
        args,
    };
    Ok(Decoded::Complete {
        message,
        consumed: frame.len(),
    })
}

/// Decodes one reply from the start of `bytes`. A reply may carry at most one value.
pub fn decode_reply(bytes: &[u8]) -> Result<Decoded<Reply>, DecodeError> {
    let (frame, header) = match split_frame(bytes)? {
        Split::Frame(frame, header) => (frame, header),
        Split::Incomplete(needed) => return Ok(Decoded::Incomplete { needed }),
    };
    if header.argc > 1 {
        return Err(DecodeError::TooManyReplyValues { argc: header.argc });
    }
    let args = read_args(frame, header.argc)?;
    let message = Reply {
        serial: header.serial,
        reserved: header.reserved,
        hresult: Hresult(header.id),
        args,
    };
    Ok(Decoded::Complete {
        message,
        consumed: frame.len(),
    })
}

/// Decodes one reply from the start of `bytes` into `reply`, reusing its
/// buffers: the argument vector and, when the new value has the same array
/// type as the old one (e.g. `VT_R8` array into `Variant::R8Array`), the
/// array's own vector. Once `reply` has held a reply of the same shape, this
/// allocates nothing (the slave-mode loop relies on it).
///
/// Accepts and rejects exactly what [`decode_reply`] does. On
/// `Ok(Decoded::Complete { message: (), consumed })` `reply` holds the
/// frame; on `Incomplete` or an error its contents are unspecified.
pub fn decode_reply_into(bytes: &[u8], reply: &mut Reply) -> Result<Decoded<()>, DecodeError> {
    let (frame, header) = match split_frame(bytes)? {
        Split::Frame(frame, header) => (frame, header),
        Split::Incomplete(needed) => return Ok(Decoded::Incomplete { needed }),
    };
    if header.argc > 1 {
        return Err(DecodeError::TooManyReplyValues { argc: header.argc });
    }
    read_args_into(frame, header.argc, &mut reply.args)?;
    reply.serial = header.serial;
    reply.reserved = header.reserved;
    reply.hresult = Hresult(header.id);
    Ok(Decoded::Complete {
        message: (),
        consumed: frame.len(),
    })
}

/// Decodes one frame of the given direction from the start of `bytes`.
pub fn decode(bytes: &[u8], direction: Direction) -> Result<Decoded<Message>, DecodeError> {
    fn wrap<T>(d: Decoded<T>, f: fn(T) -> Message) -> Decoded<Message> {
        match d {
            Decoded::Complete { message, consumed } => Decoded::Complete {
                message: f(message),
                consumed,
            },
            Decoded::Incomplete { needed } => Decoded::Incomplete { needed },
        }
    }
    Ok(match direction {
        Direction::Request => wrap(decode_request(bytes)?, Message::Request),
        Direction::Reply => wrap(decode_reply(bytes)?, Message::Reply),
    })
}

/// Validates the envelope and returns the frame length without decoding
/// arguments: `Ok(None)` while fewer than 5 bytes (or the whole frame) are there.
pub fn frame_len(bytes: &[u8]) -> Result<Option<usize>, DecodeError> {
    match split_frame(bytes)? {
        Split::Frame(frame, _) => Ok(Some(frame.len())),
        Split::Incomplete(_) => Ok(None),
    }
}

enum Split<'a> {
    Frame(&'a [u8], Header),
    Incomplete(usize),
}

/// Checks SOH, the length field (against the caps) and EOT; reads the header.
fn split_frame(bytes: &[u8]) -> Result<Split<'_>, DecodeError> {
    let Some(&first) = bytes.first() else {
        return Ok(Split::Incomplete(MIN_FRAME_LEN));
    };
    if first != SOH {
        return Err(DecodeError::BadStart { found: first });
    }
    let Some(len_bytes) = bytes.get(1..5) else {
        return Ok(Split::Incomplete(MIN_FRAME_LEN - bytes.len()));
    };
    let len = u32::get(len_bytes)?;
    if (len as usize) < MIN_FRAME_LEN {
        return Err(DecodeError::FrameTooShort { len });
    }
    if len as usize > MAX_FRAME_LEN {
        return Err(DecodeError::FrameTooLong {
            len,
            max: MAX_FRAME_LEN as u32,
        });
    }
    let len = len as usize;
    let Some(frame) = bytes.get(..len) else {
        return Ok(Split::Incomplete(len - bytes.len()));
    };
    let last = frame[len - 1];
    if last != EOT {
        return Err(DecodeError::BadEnd { found: last });
    }
    let mut r = Reader::new(&frame[5..HEADER_LEN]);
    let header = Header {
        serial: r.fixed(0)?,
        reserved: r.fixed(0)?,
        id: r.fixed(0)?,
        argc: r.fixed(0)?,
    };
    Ok(Split::Frame(frame, header))
}

/// Reads `argc` length-prefixed arguments filling exactly the frame body.
fn read_args(frame: &[u8], argc: u16) -> Result<Vec<Variant>, DecodeError> {
    let body = &frame[HEADER_LEN..frame.len() - 1];
    // Each argument takes at least 4 (prefix) + 6 (vt, count) bytes.
    let mut args = Vec::with_capacity(usize::from(argc).min(body.len() / 10));
    let mut r = Reader::new(body);
    for index in 0..argc {
        args.push(read_arg(&mut r, index)?);
    }
    if r.remaining() != 0 {
        return Err(DecodeError::TrailingBytes {
            count: r.remaining(),
        });
    }
    Ok(args)
}

/// [`read_args`] into an existing vector, reusing its elements.
fn read_args_into(frame: &[u8], argc: u16, args: &mut Vec<Variant>) -> Result<(), DecodeError> {
    let body = &frame[HEADER_LEN..frame.len() - 1];
    let mut r = Reader::new(body);
    let argc = usize::from(argc);
    args.truncate(argc);
    for index in 0..argc {
        let (body, declared) = arg_body(&mut r, index as u16)?;
        let mut inner = Reader::new(body);
        match args.get_mut(index) {
            Some(slot) => read_variant_into(&mut inner, 0, slot)?,
            None => args.push(read_variant(&mut inner, 0)?),
        }
        check_arg_used(&inner, index as u16, declared)?;
    }
    if r.remaining() != 0 {
        return Err(DecodeError::TrailingBytes {
            count: r.remaining(),
        });
    }
    Ok(())
}

/// The u32 length prefix of argument `index` and the body it covers.
fn arg_body<'a>(r: &mut Reader<'a>, index: u16) -> Result<(&'a [u8], u32), DecodeError> {
    let truncated = |needed: usize, available: usize| DecodeError::ArgumentTruncated {
        index,
        needed,
        available,
    };
    let prefix = r.take(4).map_err(|_| truncated(4, r.remaining()))?;
    let declared = u32::get(prefix)?;
    let body = r
        .take(declared as usize)
        .map_err(|_| truncated(declared as usize, r.remaining()))?;
    Ok((body, declared))
}

fn read_arg(r: &mut Reader<'_>, index: u16) -> Result<Variant, DecodeError> {
    let (body, declared) = arg_body(r, index)?;
    let mut inner = Reader::new(body);
    let value = read_variant(&mut inner, 0)?;
    check_arg_used(&inner, index, declared)?;
    Ok(value)
}

/// An argument's VARIANT must use exactly the bytes its prefix declares.
fn check_arg_used(inner: &Reader<'_>, index: u16, declared: u32) -> Result<(), DecodeError> {
    if inner.remaining() != 0 {
        return Err(DecodeError::ArgumentLengthMismatch {
            index,
            declared,
            used: inner.pos,
        });
    }
    Ok(())
}

/// A bounds-checked cursor; every read fails with `VariantTruncated` at the end.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Reader { bytes, pos: 0 }
    }

    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn take_for(&mut self, n: usize, vt: u16) -> Result<&'a [u8], DecodeError> {
        let available = self.remaining();
        if n > available {
            return Err(DecodeError::VariantTruncated {
                vt,
                needed: n,
                available,
            });
        }
        let out = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        self.take_for(n, 0)
    }

    fn fixed<T: Fixed>(&mut self, vt: u16) -> Result<T, DecodeError> {
        T::get(self.take_for(T::SIZE, vt)?)
    }
}

/// Reads a full VARIANT body (vt, count, payload).
fn read_variant(r: &mut Reader<'_>, depth: u8) -> Result<Variant, DecodeError> {
    let vt: u16 = r.fixed(0)?;
    let count: u32 = r.fixed(vt)?;
    if vt & vt::ARRAY != 0 {
        return read_array(r, vt, count, depth);
    }
    if count != 1 {
        return Err(DecodeError::ScalarCount { vt, count });
    }
    read_scalar(r, vt)
}

/// [`read_variant`] into `slot`, reusing its vector when the wire type
/// matches the slot's array type (or BSTR); otherwise replaces it.
fn read_variant_into(r: &mut Reader<'_>, depth: u8, slot: &mut Variant) -> Result<(), DecodeError> {
    let start = r.pos;
    let code: u16 = r.fixed(0)?;
    let count: u32 = r.fixed(code)?;
    if code & vt::ARRAY != 0 && count <= MAX_ARRAY_LEN {
        let n = count as usize;
        macro_rules! reuse {
            ($($vt:path => $variant:ident),* $(,)?) => {
                match (code & !vt::ARRAY, &mut *slot) {
                    $(($vt, Variant::$variant(v)) => return fill_fixed_array(r, code, n, v),)*
                    (vt::VARIANT, Variant::VariantArray(v)) => {
                        return fill_variant_array(r, code, n, depth, v)
                    }
                    _ => {}
                }
            };
        }
        reuse!(
            vt::R8 => R8Array,
            vt::I4 => I4Array,
            vt::I2 => I2Array,
            vt::R4 => R4Array,
            vt::UI1 => Ui1Array,
            vt::BOOL => BoolArray,
        );
    }
    if code == vt::BSTR && count == 1 {
        if let Variant::Bstr(s) = slot {
            return read_bstr_into(r, s);
        }
    }
    r.pos = start;
    *slot = read_variant(r, depth)?;
    Ok(())
}

fn fill_fixed_array<T: Fixed>(
    r: &mut Reader<'_>,
    code: u16,
    n: usize,
    out: &mut Vec<T>,
) -> Result<(), DecodeError> {
    let bytes = r.take_for(n * T::SIZE, code)?;
    out.clear();
    for chunk in bytes.chunks_exact(T::SIZE) {
        out.push(T::get(chunk)?);
    }
    Ok(())
}

fn fill_variant_array(
    r: &mut Reader<'_>,
    code: u16,
    n: usize,
    depth: u8,
    out: &mut Vec<Variant>,
) -> Result<(), DecodeError> {
    if depth >= MAX_NESTING_DEPTH {
        return Err(DecodeError::NestingTooDeep {
            max: MAX_NESTING_DEPTH,
        });
    }
    ensure_room(r, code, n, 6)?;
    out.truncate(n);
    for i in 0..n {
        match out.get_mut(i) {
            Some(slot) => read_variant_into(r, depth + 1, slot)?,
            None => out.push(read_variant(r, depth + 1)?),
        }
    }
    Ok(())
}

fn read_scalar(r: &mut Reader<'_>, code: u16) -> Result<Variant, DecodeError> {
    Ok(match code {
        vt::EMPTY => Variant::Empty,
        vt::NULL => Variant::Null,
        vt::I2 => Variant::I2(r.fixed(code)?),
        vt::I4 => Variant::I4(r.fixed(code)?),
        vt::R4 => Variant::R4(r.fixed(code)?),
        vt::R8 => Variant::R8(r.fixed(code)?),
        vt::CY => Variant::Cy(r.fixed(code)?),
        vt::DATE => Variant::Date(r.fixed(code)?),
        vt::BSTR => Variant::Bstr(read_bstr(r)?),
        vt::ERROR => Variant::Error(r.fixed(code)?),
        vt::BOOL => Variant::Bool(r.fixed(code)?),
        vt::UI1 => Variant::Ui1(r.fixed(code)?),
        vt::UI2 => Variant::Ui2(r.fixed(code)?),
        vt::UI4 => Variant::Ui4(r.fixed(code)?),
        vt::I8 => Variant::I8(r.fixed(code)?),
        vt::UI8 => Variant::Ui8(r.fixed(code)?),
        _ => return Err(DecodeError::UnknownVariantType { vt: code }),
    })
}

fn read_array(
    r: &mut Reader<'_>,
    code: u16,
    count: u32,
    depth: u8,
) -> Result<Variant, DecodeError> {
    if count > MAX_ARRAY_LEN {
        return Err(DecodeError::ArrayTooLong {
            vt: code,
            count,
            max: MAX_ARRAY_LEN,
        });
    }
    let n = count as usize;
    Ok(match code & !vt::ARRAY {
        vt::I2 => Variant::I2Array(read_fixed_array(r, code, n)?),
        vt::I4 => Variant::I4Array(read_fixed_array(r, code, n)?),
        vt::R4 => Variant::R4Array(read_fixed_array(r, code, n)?),
        vt::R8 => Variant::R8Array(read_fixed_array(r, code, n)?),
        vt::CY => Variant::CyArray(read_fixed_array(r, code, n)?),
        vt::DATE => Variant::DateArray(read_fixed_array(r, code, n)?),
        vt::ERROR => Variant::ErrorArray(read_fixed_array(r, code, n)?),
        vt::BOOL => Variant::BoolArray(read_fixed_array(r, code, n)?),
        vt::UI1 => Variant::Ui1Array(read_fixed_array(r, code, n)?),
        vt::UI2 => Variant::Ui2Array(read_fixed_array(r, code, n)?),
        vt::UI4 => Variant::Ui4Array(read_fixed_array(r, code, n)?),
        vt::I8 => Variant::I8Array(read_fixed_array(r, code, n)?),
        vt::UI8 => Variant::Ui8Array(read_fixed_array(r, code, n)?),
        vt::BSTR => Variant::BstrArray(read_bstr_array(r, code, n)?),
        vt::VARIANT => Variant::VariantArray(read_variant_array(r, code, n, depth)?),
        _ => return Err(DecodeError::UnknownVariantType { vt: code }),
    })
}

/// Takes all `n` elements' bytes first, so the allocation never outgrows the input.
fn read_fixed_array<T: Fixed>(
    r: &mut Reader<'_>,
    code: u16,
    n: usize,
) -> Result<Vec<T>, DecodeError> {
    let bytes = r.take_for(n * T::SIZE, code)?;
    bytes.chunks_exact(T::SIZE).map(T::get).collect()
}

/// Checks that `n` elements of at least `min_size` bytes can fit before allocating.
fn ensure_room(r: &Reader<'_>, code: u16, n: usize, min_size: usize) -> Result<(), DecodeError> {
    let needed = n * min_size;
    if needed > r.remaining() {
        return Err(DecodeError::VariantTruncated {
            vt: code,
            needed,
            available: r.remaining(),
        });
    }
    Ok(())
}

fn read_bstr_array(r: &mut Reader<'_>, code: u16, n: usize) -> Result<Vec<String>, DecodeError> {
    ensure_room(r, code, n, 4)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        out.push(read_bstr(r)?);
    }
    Ok(out)
}

fn read_variant_array(
    r: &mut Reader<'_>,
    code: u16,
    n: usize,
    depth: u8,
) -> Result<Vec<Variant>, DecodeError> {
    if depth >= MAX_NESTING_DEPTH {
        return Err(DecodeError::NestingTooDeep {
            max: MAX_NESTING_DEPTH,
        });
    }
    ensure_room(r, code, n, 6)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        out.push(read_variant(r, depth + 1)?);
    }
    Ok(out)
}

/// BSTR payload: u32 byte length (even), then UTF-16LE.
fn read_bstr(r: &mut Reader<'_>) -> Result<String, DecodeError> {
    let mut s = String::new();
    read_bstr_into(r, &mut s)?;
    Ok(s)
}

/// [`read_bstr`] into an existing string (no allocation when it has room).
fn read_bstr_into(r: &mut Reader<'_>, s: &mut String) -> Result<(), DecodeError> {
    let len: u32 = r.fixed(vt::BSTR)?;
    if len % 2 != 0 {
        return Err(DecodeError::OddStringLength { len });
    }
    let bytes = r.take_for(len as usize, vt::BSTR)?;
    let units = bytes
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]));
    s.clear();
    s.reserve(bytes.len() / 2);
    for ch in char::decode_utf16(units) {
        s.push(ch.map_err(|_| DecodeError::InvalidUtf16)?);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
            .collect()
    }

    #[test]
    fn service_start_worked_example_encodes_as_in_the_reference() {
        let req = Request {
            serial: 1,
            reserved: 0,
            func: FuncId::ServiceStart,
            args: vec![Variant::Bstr(String::new())],
        };
        let mut buf = Vec::new();
        encode_request(&req, &mut buf).unwrap();
        assert_eq!(
            buf,
            hex("011e000000010000000100000001000a0000000800010000000000000004")
        );
    }

    #[test]
    fn every_prefix_of_a_frame_is_incomplete() {
        let bytes = hex("011e000000010000000100000001000a0000000800010000000000000004");
        for cut in 0..bytes.len() {
            match decode_request(&bytes[..cut]).unwrap() {
                Decoded::Incomplete { needed } => {
                    assert!(needed >= 1 && cut + needed <= bytes.len())
                }
                Decoded::Complete { .. } => panic!("prefix of {cut} bytes decoded"),
            }
        }
    }

    #[test]
    fn encode_appends_and_error_leaves_buffer_untouched() {
        let mut buf = vec![0xAA];
        let rep = Reply {
            serial: 1,
            reserved: 0,
            hresult: Hresult::S_OK,
            args: vec![Variant::Empty, Variant::Empty],
        };
        assert!(encode_reply(&rep, &mut buf).is_err());
        assert_eq!(buf, vec![0xAA]);
        let deep =
            (0..=MAX_NESTING_DEPTH).fold(Variant::Empty, |v, _| Variant::VariantArray(vec![v]));
        let req = Request {
            serial: 1,
            reserved: 0,
            func: FuncId::RobotExecute,
            args: vec![deep],
        };
        assert_eq!(
            encode_request(&req, &mut buf),
            Err(EncodeError::NestingTooDeep {
                max: MAX_NESTING_DEPTH
            })
        );
        assert_eq!(buf, vec![0xAA]);
    }

    #[test]
    fn two_frames_in_one_buffer_decode_in_turn() {
        let mut buf = Vec::new();
        let rep = Reply {
            serial: 9,
            reserved: 0,
            hresult: Hresult::S_EXECUTING,
            args: vec![],
        };
        encode_reply(&rep, &mut buf).unwrap();
        let first = buf.len();
        encode_reply(
            &Reply {
                serial: 9,
                hresult: Hresult::S_OK,
                ..rep.clone()
            },
            &mut buf,
        )
        .unwrap();
        let Decoded::Complete { message, consumed } = decode_reply(&buf).unwrap() else {
            panic!("incomplete")
        };
        assert_eq!((message.hresult, consumed), (Hresult::S_EXECUTING, first));
        let Decoded::Complete { message, .. } = decode_reply(&buf[consumed..]).unwrap() else {
            panic!("incomplete")
        };
        assert_eq!(message.hresult, Hresult::S_OK);
    }
}

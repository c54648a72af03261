//! Error types of the b-CAP module, one enum per concern.
//!
//! The client keeps two layers apart: [`LinkError`] (I/O, timeouts,
//! malformed frames: the conversation itself failed) and
//! [`BcapError::Controller`] (the controller understood the call and
//! refused it with an HRESULT). None of the payloads allocate.

use std::io;
use std::time::Duration;

use thiserror::Error;

use super::message::{FuncId, Hresult};

/// A malformed frame or VARIANT body. Every distinct defect has its own variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// The first byte is not SOH (`0x01`).
    #[error("frame does not start with SOH (0x01): found 0x{found:02x}")]
    BadStart {
        /// The byte found instead.
        found: u8,
    },
    /// The last byte of the frame is not EOT (`0x04`).
    #[error("frame does not end with EOT (0x04): found 0x{found:02x}")]
    BadEnd {
        /// The byte found instead.
        found: u8,
    },
    /// The length field is below the 16-byte minimum frame.
    #[error("length field {len} is below the 16-byte minimum frame")]
    FrameTooShort {
        /// The length field \[bytes\].
        len: u32,
    },
    /// The length field exceeds the frame cap; rejected before reading or allocating.
    #[error("length field {len} exceeds the frame cap of {max} bytes")]
    FrameTooLong {
        /// The length field \[bytes\].
        len: u32,
        /// The cap in force \[bytes\].
        max: u32,
    },
    /// A request names a function id outside 1..=137.
    #[error("request {serial} names unknown function id {id}")]
    UnknownFunction {
        /// The id field.
        id: i32,
        /// The request's serial, so a server can still answer it.
        serial: u16,
    },
    /// A reply carries more than one value (Denso's client rejects these too).
    #[error("reply carries {argc} values; at most 1 is allowed")]
    TooManyReplyValues {
        /// The argc field.
        argc: u16,
    },
    /// A top-level argument (its u32 prefix or its body) runs past the frame.
    #[error("argument {index} needs {needed} bytes, {available} left in the frame")]
    ArgumentTruncated {
        /// 0-based argument index.
        index: u16,
        /// Bytes the prefix or body needs.
        needed: usize,
        /// Bytes left before EOT.
        available: usize,
    },
    /// An argument's u32 prefix disagrees with the size of the VARIANT body it holds.
    #[error("argument {index} declares {declared} bytes but its VARIANT uses {used}")]
    ArgumentLengthMismatch {
        /// 0-based argument index.
        index: u16,
        /// The u32 prefix \[bytes\].
        declared: u32,
        /// Bytes the VARIANT body really used.
        used: usize,
    },
    /// Bytes remain between the last argument and EOT.
    #[error("{count} bytes left over after the last argument")]
    TrailingBytes {
        /// Number of unexplained bytes.
        count: usize,
    },
    /// A VARIANT header or payload runs past its argument.
    #[error("VARIANT (vt 0x{vt:04x}) needs {needed} bytes, {available} available")]
    VariantTruncated {
        /// The type being read (0 while reading the header itself).
        vt: u16,
        /// Bytes needed \[bytes\].
        needed: usize,
        /// Bytes available \[bytes\].
        available: usize,
    },
    /// A type code this decoder does not accept (Denso's C decoder would read garbage).
    #[error("unsupported VARIANT type 0x{vt:04x}")]
    UnknownVariantType {
        /// The vt field.
        vt: u16,
    },
    /// A scalar whose count field is not 1.
    #[error("scalar VARIANT (vt 0x{vt:04x}) has count {count}; scalars carry 1")]
    ScalarCount {
        /// The vt field.
        vt: u16,
        /// The count field.
        count: u32,
    },
    /// An array whose element count exceeds the array cap.
    #[error("array (vt 0x{vt:04x}) has {count} elements; the cap is {max}")]
    ArrayTooLong {
        /// The vt field.
        vt: u16,
        /// The count field.
        count: u32,
        /// The cap in force.
        max: u32,
    },
    /// A BSTR whose byte length is odd (UTF-16 needs 2 bytes per unit).
    #[error("BSTR byte length {len} is odd")]
    OddStringLength {
        /// The byte length field.
        len: u32,
    },
    /// A BSTR that is not valid UTF-16 (e.g. a lone surrogate).
    #[error("BSTR is not valid UTF-16")]
    InvalidUtf16,
    /// A VT_BOOL that is neither 0 nor -1 (`0xFFFF`).
    #[error("VT_BOOL value {value} is neither 0 nor -1")]
    InvalidBool {
        /// The raw i16.
        value: i16,
    },
    /// VARIANT arrays nested deeper than the nesting cap.
    #[error("VARIANT arrays nested deeper than {max} levels")]
    NestingTooDeep {
        /// The cap in force.
        max: u8,
    },
}

/// A value that cannot be put on the wire within the codec's caps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// The encoded frame would exceed the frame cap.
    #[error("encoded frame of {len} bytes exceeds the cap of {max} bytes")]
    FrameTooLong {
        /// Encoded size \[bytes\].
        len: usize,
        /// The cap \[bytes\].
        max: usize,
    },
    /// More arguments than the u16 argc field can count.
    #[error("{count} arguments do not fit the u16 argc field")]
    TooManyArguments {
        /// Number of arguments given.
        count: usize,
    },
    /// A reply with more than one value (clients reject these).
    #[error("a reply may carry at most 1 value, got {count}")]
    TooManyReplyValues {
        /// Number of values given.
        count: usize,
    },
    /// An array longer than the array cap.
    #[error("array of {count} elements exceeds the cap of {max}")]
    ArrayTooLong {
        /// Number of elements.
        count: usize,
        /// The cap.
        max: u32,
    },
    /// VARIANT arrays nested deeper than the nesting cap.
    #[error("VARIANT arrays nested deeper than {max} levels")]
    NestingTooDeep {
        /// The cap.
        max: u8,
    },
}

/// The socket operation that failed or timed out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Operation {
    /// Opening the TCP connection or binding the UDP socket.
    Connect,
    /// Writing a request.
    Send,
    /// Waiting for a reply.
    Receive,
}

/// The conversation with the controller failed: transport, framing or timing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum LinkError {
    /// An operation did not complete within its timeout.
    #[error("{op:?} timed out after {after:?}")]
    Timeout {
        /// What was being done.
        op: Operation,
        /// The timeout that ran out (for UDP receive: all attempts together).
        after: Duration,
    },
    /// The operating system reported an I/O error.
    #[error("{op:?} failed: {kind}")]
    Io {
        /// What was being done.
        op: Operation,
        /// The error kind reported by the OS.
        kind: io::ErrorKind,
    },
    /// The peer closed the TCP connection; the client is now closed.
    #[error("connection closed by the peer ({buffered} bytes of an unfinished frame pending)")]
    Closed {
        /// Bytes of a partial frame received before the close (0: closed between frames).
        buffered: usize,
    },
    /// TCP: the receive timeout ran out in the middle of a frame; the
    /// client closed, since the stream is out of step.
    #[error("timed out with {buffered} bytes of an unfinished frame ({needed} more needed)")]
    TruncatedFrame {
        /// Bytes of the partial frame received.
        buffered: usize,
        /// Bytes still missing (0 if unknown).
        needed: usize,
    },
    /// A received frame is malformed. On TCP the client closes (the stream is out of step).
    #[error("malformed reply: {0}")]
    Decode(#[from] DecodeError),
    /// The request could not be encoded.
    #[error("request cannot be encoded: {0}")]
    Encode(#[from] EncodeError),
    /// A well-formed reply to a serial this client did not recently send.
    #[error("reply serial {received} does not match request serial {expected}")]
    UnexpectedSerial {
        /// Serial of the request in flight.
        expected: u16,
        /// Serial in the reply.
        received: u16,
    },
    /// A UDP datagram whose size disagrees with its frame's length field.
    #[error("datagram of {received} bytes holds a frame whose length field says {declared}")]
    DatagramSize {
        /// Datagram size \[bytes\].
        received: usize,
        /// The frame's length field \[bytes\].
        declared: usize,
    },
    /// A UDP frame above the 503-byte transport maximum (`E_TOO_MUCH_DATA`).
    #[error("UDP frame of {len} bytes exceeds the {max}-byte datagram maximum")]
    DatagramTooLong {
        /// Frame size \[bytes\].
        len: usize,
        /// The maximum \[bytes\].
        max: usize,
    },
    /// The client was closed (by the peer, a fatal error, or `close`).
    #[error("the client is closed")]
    NotConnected,
}

/// Failure of a b-CAP call: the link failed, or the controller refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum BcapError {
    /// Transport, framing or timeout failure.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The controller answered with a failure HRESULT.
    #[error("{func} refused by the controller: {hresult}")]
    Controller {
        /// The function that failed.
        func: FuncId,
        /// The controller's code.
        hresult: Hresult,
    },
    /// The controller succeeded but returned a value of the wrong shape.
    #[error("{func} returned an unexpected value; expected {expected}")]
    UnexpectedReply {
        /// The function called.
        func: FuncId,
        /// What was expected, e.g. `"VT_I4 handle"`.
        expected: &'static str,
    },
    /// A settings struct failed validation.
    #[error("invalid settings: {reason}")]
    InvalidSettings {
        /// What is wrong.
        reason: &'static str,
    },
}

/// Failure of a slave-mode session.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[non_exhaustive]
pub enum SessionError {
    /// The underlying b-CAP call failed; the session has left slave mode.
    #[error(transparent)]
    Bcap(#[from] BcapError),
    /// A target with the wrong number of joints.
    #[error("target has {got} joints, the arm has {expected}")]
    JointCount {
        /// Joints configured.
        expected: usize,
        /// Joints given.
        got: usize,
    },
    /// A target joint is NaN or infinite.
    #[error("target joint {joint} is not finite")]
    NotFinite {
        /// 0-based joint index.
        joint: usize,
    },
    /// A target joint outside its position limits; refused before sending.
    #[error("joint {joint} target {value} rad outside [{lower}, {upper}] rad")]
    JointLimit {
        /// 0-based joint index.
        joint: usize,
        /// The target \[rad\].
        value: f64,
        /// Lower limit \[rad\].
        lower: f64,
        /// Upper limit \[rad\].
        upper: f64,
    },
    /// A target jumping farther than the velocity limit allows in one period; refused before sending.
    #[error("joint {joint} step {step} rad exceeds {max_step} rad per command period")]
    JointStep {
        /// 0-based joint index.
        joint: usize,
        /// |target - previous command| \[rad\].
        step: f64,
        /// velocity limit × period \[rad\].
        max_step: f64,
    },
    /// The limits or session settings are inconsistent.
    #[error("invalid session settings: {reason}")]
    InvalidSettings {
        /// What is wrong.
        reason: &'static str,
    },
    /// The session already left slave mode (after an error or `finish`).
    #[error("the session has left slave mode")]
    Closed,
    /// Mode 0 only: the controller's buffer is full (`E_BUF_FULL`); the
    /// target was not taken, the session stays in slave mode: try again
    /// next cycle.
    #[error("the controller's slave buffer is full (E_BUF_FULL): try again next cycle")]
    BufferFull,
    /// The controller refused a slvMove with `hresult`; the session left
    /// slave mode and, as its [`Recovery`](super::Recovery) setting asked,
    /// ran ClearError, Motor on and slvChangeMode: it is in slave mode
    /// again, at the pose the controller reported (the target was not run).
    #[error("slvMove refused ({hresult}); recovered: back in slave mode")]
    Recovered {
        /// The controller's code for the refused slvMove.
        hresult: Hresult,
    },
}

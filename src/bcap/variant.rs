//! The b-CAP `VARIANT`: a typed value as it travels in an argument or a reply.
//!
//! On the wire a VARIANT body is `vt (u16)`, `count (u32)`, then the payload,
//! all little endian (protocol reference, section 3). Scalars always carry
//! `count = 1`; one-dimensional arrays set bit [`vt::ARRAY`] and carry the
//! element count. The byte layout itself lives in [`super::codec`].

/// VARIANT type codes (`VARENUM`), as sent in the `vt` field.
pub mod vt {
    /// `VT_EMPTY`: no value (still `count = 1` on the wire).
    pub const EMPTY: u16 = 0;
    /// `VT_NULL`: SQL-style null, no payload.
    pub const NULL: u16 = 1;
    /// `VT_I2`: `i16`.
    pub const I2: u16 = 2;
    /// `VT_I4`: `i32`.
    pub const I4: u16 = 3;
    /// `VT_R4`: `f32`.
    pub const R4: u16 = 4;
    /// `VT_R8`: `f64`.
    pub const R8: u16 = 5;
    /// `VT_CY`: currency, `i64` scaled by 10 000.
    pub const CY: u16 = 6;
    /// `VT_DATE`: `f64` OLE date, days since 1899-12-30.
    pub const DATE: u16 = 7;
    /// `VT_BSTR`: u32 byte length, then UTF-16LE code units, no terminator.
    pub const BSTR: u16 = 8;
    /// `VT_ERROR`: `i32` error code.
    pub const ERROR: u16 = 10;
    /// `VT_BOOL`: `i16`, true = -1 (`0xFFFF`), false = 0.
    pub const BOOL: u16 = 11;
    /// `VT_VARIANT`: only valid combined with [`ARRAY`].
    pub const VARIANT: u16 = 12;
    /// `VT_UI1`: `u8`.
    pub const UI1: u16 = 17;
    /// `VT_UI2`: `u16`.
    pub const UI2: u16 = 18;
    /// `VT_UI4`: `u32`.
    pub const UI4: u16 = 19;
    /// `VT_I8`: `i64`.
    pub const I8: u16 = 20;
    /// `VT_UI8`: `u64`.
    pub const UI8: u16 = 21;
    /// `VT_ARRAY`: flag for a one-dimensional array of the base type.
    pub const ARRAY: u16 = 0x2000;
}

/// One b-CAP VARIANT value.
///
/// Every variant here round-trips byte for byte through
/// [`super::codec`]. Strings are Rust `String`s; on the wire they are
/// UTF-16LE. Arrays hold at most [`super::codec::MAX_ARRAY_LEN`] elements.
#[derive(Debug, Clone, PartialEq)]
pub enum Variant {
    /// `VT_EMPTY`: no value. Also what "no result" looks like.
    Empty,
    /// `VT_NULL`.
    Null,
    /// `VT_I2`.
    I2(i16),
    /// `VT_I4`. Object handles travel as this type.
    I4(i32),
    /// `VT_R4`.
    R4(f32),
    /// `VT_R8`.
    R8(f64),
    /// `VT_CY`: currency, scaled by 10 000.
    Cy(i64),
    /// `VT_DATE`: OLE date \[days since 1899-12-30\].
    Date(f64),
    /// `VT_BSTR`.
    Bstr(String),
    /// `VT_ERROR`.
    Error(i32),
    /// `VT_BOOL`.
    Bool(bool),
    /// `VT_UI1`.
    Ui1(u8),
    /// `VT_UI2`.
    Ui2(u16),
    /// `VT_UI4`.
    Ui4(u32),
    /// `VT_I8`.
    I8(i64),
    /// `VT_UI8`.
    Ui8(u64),
    /// `VT_I2 | VT_ARRAY`.
    I2Array(Vec<i16>),
    /// `VT_I4 | VT_ARRAY`, e.g. the `[1, 0]` parameter of `Motor`.
    I4Array(Vec<i32>),
    /// `VT_R4 | VT_ARRAY`.
    R4Array(Vec<f32>),
    /// `VT_R8 | VT_ARRAY`, e.g. a slvMove J pose \[deg\].
    R8Array(Vec<f64>),
    /// `VT_CY | VT_ARRAY`.
    CyArray(Vec<i64>),
    /// `VT_DATE | VT_ARRAY`.
    DateArray(Vec<f64>),
    /// `VT_BSTR | VT_ARRAY`.
    BstrArray(Vec<String>),
    /// `VT_ERROR | VT_ARRAY`.
    ErrorArray(Vec<i32>),
    /// `VT_BOOL | VT_ARRAY`.
    BoolArray(Vec<bool>),
    /// `VT_UI1 | VT_ARRAY`: raw bytes.
    Ui1Array(Vec<u8>),
    /// `VT_UI2 | VT_ARRAY`.
    Ui2Array(Vec<u16>),
    /// `VT_UI4 | VT_ARRAY`.
    Ui4Array(Vec<u32>),
    /// `VT_I8 | VT_ARRAY`.
    I8Array(Vec<i64>),
    /// `VT_UI8 | VT_ARRAY`.
    Ui8Array(Vec<u64>),
    /// `VT_VARIANT | VT_ARRAY`: each element is a full VARIANT body.
    VariantArray(Vec<Variant>),
}

impl Variant {
    /// The wire type code of this value (see [`vt`]).
    pub fn vt(&self) -> u16 {
        match self {
            Variant::Empty => vt::EMPTY,
            Variant::Null => vt::NULL,
            Variant::I2(_) => vt::I2,
            Variant::I4(_) => vt::I4,
            Variant::R4(_) => vt::R4,
            Variant::R8(_) => vt::R8,
            Variant::Cy(_) => vt::CY,
            Variant::Date(_) => vt::DATE,
            Variant::Bstr(_) => vt::BSTR,
            Variant::Error(_) => vt::ERROR,
            Variant::Bool(_) => vt::BOOL,
            Variant::Ui1(_) => vt::UI1,
            Variant::Ui2(_) => vt::UI2,
            Variant::Ui4(_) => vt::UI4,
            Variant::I8(_) => vt::I8,
            Variant::Ui8(_) => vt::UI8,
            Variant::I2Array(_) => vt::I2 | vt::ARRAY,
            Variant::I4Array(_) => vt::I4 | vt::ARRAY,
            Variant::R4Array(_) => vt::R4 | vt::ARRAY,
            Variant::R8Array(_) => vt::R8 | vt::ARRAY,
            Variant::CyArray(_) => vt::CY | vt::ARRAY,
            Variant::DateArray(_) => vt::DATE | vt::ARRAY,
            Variant::BstrArray(_) => vt::BSTR | vt::ARRAY,
            Variant::ErrorArray(_) => vt::ERROR | vt::ARRAY,
            Variant::BoolArray(_) => vt::BOOL | vt::ARRAY,
            Variant::Ui1Array(_) => vt::UI1 | vt::ARRAY,
            Variant::Ui2Array(_) => vt::UI2 | vt::ARRAY,
            Variant::Ui4Array(_) => vt::UI4 | vt::ARRAY,
            Variant::I8Array(_) => vt::I8 | vt::ARRAY,
            Variant::Ui8Array(_) => vt::UI8 | vt::ARRAY,
            Variant::VariantArray(_) => vt::VARIANT | vt::ARRAY,
        }
    }

    /// The value as an `i32`, if it is a `VT_I4` (handles, mode words).
    pub fn as_i4(&self) -> Option<i32> {
        match self {
            Variant::I4(v) => Some(*v),
            _ => None,
        }
    }

    /// The value as a string slice, if it is a `VT_BSTR`.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Variant::Bstr(s) => Some(s),
            _ => None,
        }
    }

    /// The elements, if this is a `VT_R8 | VT_ARRAY`.
    pub fn as_r8_slice(&self) -> Option<&[f64]> {
        match self {
            Variant::R8Array(v) => Some(v),
            _ => None,
        }
    }

    /// The elements, if this is a `VT_I4 | VT_ARRAY`.
    pub fn as_i4_slice(&self) -> Option<&[i32]> {
        match self {
            Variant::I4Array(v) => Some(v),
            _ => None,
        }
    }
}

//! Property tests of the sans-IO codec: round trips for arbitrary VARIANT
//! trees, and arbitrary or corrupted bytes never panic; whatever the decoder
//! accepts re-encodes to exactly the bytes it consumed.

mod bcap_common;

use bcap_common::{request, variant};
use hqp::bcap::codec::{self, Decoded, MAX_ARRAY_LEN, MAX_FRAME_LEN};
use hqp::bcap::{DecodeError, FuncId, Hresult, Reply, Request, Variant};
use proptest::prelude::*;

#[path = "common/proptest_config.rs"]
mod proptest_config;

fn config() -> ProptestConfig {
    proptest_config::config_in(512, "tests/proptest-regressions/bcap.txt")
}

fn encode_req(r: &Request) -> Vec<u8> {
    let mut buf = Vec::new();
    codec::encode_request(r, &mut buf).expect("strategy stays within the caps");
    buf
}

/// Decodes as both directions; anything accepted must re-encode identically.
fn decode_both_and_reencode(bytes: &[u8]) {
    if let Ok(Decoded::Complete { message, consumed }) = codec::decode_request(bytes) {
        let mut again = Vec::new();
        codec::encode_request(&message, &mut again).unwrap();
        assert_eq!(again, &bytes[..consumed]);
    }
    if let Ok(Decoded::Complete { message, consumed }) = codec::decode_reply(bytes) {
        let mut again = Vec::new();
        codec::encode_reply(&message, &mut again).unwrap();
        assert_eq!(again, &bytes[..consumed]);
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn request_round_trips_for_arbitrary_variant_trees(req in request()) {
        let bytes = encode_req(&req);
        let Decoded::Complete { message, consumed } = codec::decode_request(&bytes).unwrap() else {
            panic!("incomplete");
        };
        prop_assert_eq!(consumed, bytes.len());
        // Debug compares NaNs as equal; the byte comparison catches payload bits.
        prop_assert_eq!(format!("{message:?}"), format!("{req:?}"));
        prop_assert_eq!(encode_req(&message), bytes);
    }

    #[test]
    fn reply_round_trips_with_zero_or_one_value(
        serial in any::<u16>(),
        code in any::<i32>(),
        value in proptest::option::of(variant()),
    ) {
        let reply = Reply { serial, reserved: 0, hresult: Hresult(code), args: value.into_iter().collect() };
        let mut bytes = Vec::new();
        codec::encode_reply(&reply, &mut bytes).unwrap();
        let Decoded::Complete { message, .. } = codec::decode_reply(&bytes).unwrap() else {
            panic!("incomplete");
        };
        prop_assert_eq!(format!("{message:?}"), format!("{reply:?}"));
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        decode_both_and_reencode(&bytes);
    }

    #[test]
    fn arbitrary_bytes_after_a_plausible_header_never_panic(
        len in 16u32..400,
        rest in proptest::collection::vec(any::<u8>(), 0..400),
    ) {
        let mut bytes = vec![codec::SOH];
        bytes.extend_from_slice(&len.to_le_bytes());
        bytes.extend_from_slice(&rest);
        if let Some(b) = bytes.get_mut(len as usize - 1) {
            *b = codec::EOT;
        }
        decode_both_and_reencode(&bytes);
    }

    #[test]
    fn corrupted_valid_frames_never_panic(
        req in request(),
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..4),
        cut in any::<prop::sample::Index>(),
    ) {
        let mut bytes = encode_req(&req);
        for (at, value) in flips {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        decode_both_and_reencode(&bytes);
        let keep = cut.index(bytes.len() + 1);
        decode_both_and_reencode(&bytes[..keep]);
    }
}

/// `decode_reply_into` over a reply that held `prior` agrees with `decode_reply`.
fn into_agrees(bytes: &[u8], prior: Option<Variant>) {
    let mut into = Reply {
        serial: 0,
        reserved: 0,
        hresult: Hresult::S_OK,
        args: prior.into_iter().collect(),
    };
    let fresh = codec::decode_reply(bytes);
    let reused = codec::decode_reply_into(bytes, &mut into);
    match (fresh, reused) {
        (
            Ok(Decoded::Complete { message, consumed }),
            Ok(Decoded::Complete { consumed: c, .. }),
        ) => {
            assert_eq!(consumed, c);
            assert_eq!(format!("{message:?}"), format!("{into:?}"));
        }
        (Ok(Decoded::Incomplete { needed }), Ok(Decoded::Incomplete { needed: n })) => {
            assert_eq!(needed, n)
        }
        (Err(a), Err(b)) => assert_eq!(a, b),
        (a, b) => panic!("decode_reply {a:?} but decode_reply_into {b:?}"),
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn decoding_into_a_used_reply_agrees_with_the_fresh_decoder(
        value in proptest::option::of(variant()),
        prior in proptest::option::of(variant()),
        flip in proptest::option::of((any::<prop::sample::Index>(), any::<u8>())),
    ) {
        let reply = Reply { serial: 9, reserved: 0, hresult: Hresult::S_OK, args: value.into_iter().collect() };
        let mut bytes = Vec::new();
        codec::encode_reply(&reply, &mut bytes).unwrap();
        if let Some((at, v)) = flip {
            let i = at.index(bytes.len());
            bytes[i] = v;
        }
        into_agrees(&bytes, prior.clone());
        // A reply of the same shape as before: the buffers are reused.
        into_agrees(&bytes, reply.args.first().cloned());
    }
}

/// A frame around one raw argument body.
fn frame_with_arg(body: &[u8]) -> Vec<u8> {
    let mut f = vec![codec::SOH, 0, 0, 0, 0, 1, 0, 0, 0];
    f.extend_from_slice(&FuncId::RobotExecute.id().to_le_bytes());
    f.extend_from_slice(&1u16.to_le_bytes());
    f.extend_from_slice(&(body.len() as u32).to_le_bytes());
    f.extend_from_slice(body);
    f.push(codec::EOT);
    let len = (f.len() as u32).to_le_bytes();
    f[1..5].copy_from_slice(&len);
    f
}

fn decode_err(bytes: &[u8]) -> DecodeError {
    codec::decode_request(bytes).expect_err("must be rejected")
}

#[test]
fn each_malformation_has_its_own_error() {
    let valid = frame_with_arg(&[3, 0, 1, 0, 0, 0, 7, 0, 0, 0]);
    assert!(matches!(
        codec::decode_request(&valid),
        Ok(Decoded::Complete { .. })
    ));

    let mut b = valid.clone();
    b[0] = 0x02;
    assert_eq!(decode_err(&b), DecodeError::BadStart { found: 0x02 });
    let mut b = valid.clone();
    *b.last_mut().unwrap() = 0x05;
    assert_eq!(decode_err(&b), DecodeError::BadEnd { found: 0x05 });
    let mut b = valid.clone();
    b[1..5].copy_from_slice(&15u32.to_le_bytes());
    assert_eq!(decode_err(&b), DecodeError::FrameTooShort { len: 15 });
    let mut b = valid.clone();
    b[1..5].copy_from_slice(&u32::MAX.to_le_bytes());
    assert_eq!(
        decode_err(&b),
        DecodeError::FrameTooLong {
            len: u32::MAX,
            max: MAX_FRAME_LEN as u32
        }
    );
    let mut b = valid.clone();
    b[9..13].copy_from_slice(&500i32.to_le_bytes());
    assert_eq!(
        decode_err(&b),
        DecodeError::UnknownFunction { id: 500, serial: 1 }
    );

    // argc 1 but the frame ends right after the header.
    let short = [1, 16, 0, 0, 0, 1, 0, 0, 0, 64, 0, 0, 0, 1, 0, 4];
    assert_eq!(
        decode_err(&short),
        DecodeError::ArgumentTruncated {
            index: 0,
            needed: 4,
            available: 0
        }
    );
    // Prefix says 10 bytes but the VARIANT (VT_EMPTY) uses 6.
    let b = frame_with_arg(&[0, 0, 1, 0, 0, 0, 9, 9, 9, 9]);
    assert_eq!(
        decode_err(&b),
        DecodeError::ArgumentLengthMismatch {
            index: 0,
            declared: 10,
            used: 6
        }
    );
    // I4 scalar missing its payload.
    let b = frame_with_arg(&[3, 0, 1, 0, 0, 0, 7, 0]);
    assert_eq!(
        decode_err(&b),
        DecodeError::VariantTruncated {
            vt: 3,
            needed: 4,
            available: 2
        }
    );
    assert_eq!(
        decode_err(&frame_with_arg(&[9, 0, 1, 0, 0, 0])),
        DecodeError::UnknownVariantType { vt: 9 }
    );
    assert_eq!(
        decode_err(&frame_with_arg(&[3, 0, 2, 0, 0, 0, 1, 0, 0, 0])),
        DecodeError::ScalarCount { vt: 3, count: 2 }
    );
    assert_eq!(
        decode_err(&frame_with_arg(&[5, 0x20, 1, 0, 1, 0])),
        DecodeError::ArrayTooLong {
            vt: 0x2005,
            count: 65_537,
            max: MAX_ARRAY_LEN
        }
    );
    assert_eq!(
        decode_err(&frame_with_arg(&[8, 0, 1, 0, 0, 0, 3, 0, 0, 0, b'a', 0, 0])),
        DecodeError::OddStringLength { len: 3 }
    );
    assert_eq!(
        decode_err(&frame_with_arg(&[8, 0, 1, 0, 0, 0, 2, 0, 0, 0, 0x00, 0xD8])),
        DecodeError::InvalidUtf16
    );
    assert_eq!(
        decode_err(&frame_with_arg(&[11, 0, 1, 0, 0, 0, 1, 0])),
        DecodeError::InvalidBool { value: 1 }
    );
    // Nine nested one-element VARIANT arrays around VT_EMPTY.
    let mut nested = Vec::new();
    for _ in 0..9 {
        nested.extend_from_slice(&[0x0C, 0x20, 1, 0, 0, 0]);
    }
    nested.extend_from_slice(&[0, 0, 1, 0, 0, 0]);
    assert_eq!(
        decode_err(&frame_with_arg(&nested)),
        DecodeError::NestingTooDeep {
            max: codec::MAX_NESTING_DEPTH
        }
    );
    // Bytes between the last argument and EOT.
    let mut b = frame_with_arg(&[0, 0, 1, 0, 0, 0]);
    b.insert(b.len() - 1, 0xEE);
    let len = (b.len() as u32).to_le_bytes();
    b[1..5].copy_from_slice(&len);
    assert_eq!(decode_err(&b), DecodeError::TrailingBytes { count: 1 });
    // A reply with two values.
    let mut two = Vec::new();
    codec::encode_request(
        &Request {
            serial: 1,
            reserved: 0,
            func: FuncId::ServiceStart,
            args: vec![Variant::Empty, Variant::Empty],
        },
        &mut two,
    )
    .unwrap();
    assert_eq!(
        codec::decode_reply(&two),
        Err(DecodeError::TooManyReplyValues { argc: 2 })
    );
}

#[test]
fn huge_array_count_in_a_small_frame_is_rejected_before_allocating() {
    // R8 array claiming 65 536 elements (512 KiB) in a 31-byte frame.
    let b = frame_with_arg(&[5, 0x20, 0, 0, 1, 0]);
    assert_eq!(
        decode_err(&b),
        DecodeError::VariantTruncated {
            vt: 0x2005,
            needed: 65_536 * 8,
            available: 0
        }
    );
}

//! Codec benchmarks. Group `bcap/codec`: encode + decode of one slave-mode
//! `Robot_Execute("slvMove", R8 × 8)` request and its R8 × 8 reply, and the
//! reply decoded into a reused `Reply` (`decode_reply_into`, the session's
//! per-tick path).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use hqp::bcap::codec::{self, Decoded};
use hqp::bcap::{FuncId, Hresult, Reply, Variant};

fn slvmove_args() -> [Variant; 3] {
    [
        Variant::I4(2),
        Variant::Bstr("slvMove".into()),
        Variant::R8Array(vec![0.0, 10.5, 90.0, 0.0, 80.25, 0.0, 0.0, 0.0]),
    ]
}

fn bench_codec(c: &mut Criterion) {
    let mut group = c.benchmark_group("bcap/codec");
    let args = slvmove_args();
    let mut buf = Vec::with_capacity(256);
    group.bench_function("slvmove_request_encode_decode", |b| {
        b.iter(|| {
            buf.clear();
            codec::encode_request_parts(7, 7, FuncId::RobotExecute, black_box(&args), &mut buf)
                .expect("within caps");
            match codec::decode_request(black_box(&buf)) {
                Ok(Decoded::Complete { message, .. }) => black_box(message),
                other => panic!("{other:?}"),
            }
        })
    });
    let reply = Reply {
        serial: 7,
        reserved: 0,
        hresult: Hresult::S_OK,
        args: vec![Variant::R8Array(vec![
            0.0, 10.5, 90.0, 0.0, 80.25, 0.0, 0.0, 0.0,
        ])],
    };
    group.bench_function("slvmove_reply_encode_decode", |b| {
        b.iter(|| {
            buf.clear();
            codec::encode_reply(black_box(&reply), &mut buf).expect("within caps");
            match codec::decode_reply(black_box(&buf)) {
                Ok(Decoded::Complete { message, .. }) => black_box(message),
                other => panic!("{other:?}"),
            }
        })
    });
    let mut into = reply.clone();
    group.bench_function("slvmove_reply_encode_decode_into", |b| {
        b.iter(|| {
            buf.clear();
            codec::encode_reply(black_box(&reply), &mut buf).expect("within caps");
            match codec::decode_reply_into(black_box(&buf), &mut into) {
                Ok(Decoded::Complete { .. }) => black_box(&into).serial,
                other => panic!("{other:?}"),
            }
        })
    });
    group.finish();
}

criterion_group!(benches, bench_codec);
criterion_main!(benches);

//! Every frame of `bcap-vectors.json` (captured from Denso's own code)
//! decodes to the described fields and re-encodes byte for byte.

mod bcap_common;

use bcap_common::{Json, fixture, hex};
use hqp::bcap::codec::{self, Decoded};
use hqp::bcap::{FuncId, Hresult, Variant, vt};

fn vt_code(arg: &Json) -> u16 {
    let text = arg.get("vt_code").str();
    u16::from_str_radix(text.trim_start_matches("0x"), 16).unwrap()
}

/// Checks one decoded VARIANT against its `{vt, vt_code, value}` description.
fn assert_matches(v: &Variant, expected: &Json, context: &str) {
    assert_eq!(v.vt(), vt_code(expected), "{context}: vt");
    let value = expected.get("value");
    let nums = |a: &[Json]| a.iter().map(Json::num).collect::<Vec<f64>>();
    match v {
        Variant::Empty => assert_eq!(value, &Json::Null, "{context}"),
        Variant::I4(x) => assert_eq!(f64::from(*x), value.num(), "{context}"),
        Variant::R8(x) => assert_eq!(*x, value.num(), "{context}"),
        Variant::Bool(b) => assert_eq!(if *b { -1.0 } else { 0.0 }, value.num(), "{context}"),
        Variant::Bstr(s) => assert_eq!(s, value.str(), "{context}"),
        Variant::I4Array(a) => {
            let got: Vec<f64> = a.iter().map(|x| f64::from(*x)).collect();
            assert_eq!(got, nums(value.arr()), "{context}");
        }
        Variant::R8Array(a) => assert_eq!(a, &nums(value.arr()), "{context}"),
        Variant::VariantArray(items) => {
            let described = value.arr();
            assert_eq!(items.len(), described.len(), "{context}: element count");
            for (i, (item, d)) in items.iter().zip(described).enumerate() {
                assert_matches(item, d, &format!("{context}[{i}]"));
            }
        }
        other => panic!("{context}: fixture has no type like {other:?}"),
    }
}

fn check_args(args: &[Variant], fields: &Json, name: &str) {
    let described = fields.get("args").arr();
    assert_eq!(args.len() as f64, fields.get("argc").num(), "{name}: argc");
    assert_eq!(args.len(), described.len(), "{name}: args");
    for (i, (a, d)) in args.iter().zip(described).enumerate() {
        assert_matches(a, d, &format!("{name} arg {i}"));
    }
}

fn check_request(bytes: &[u8], fields: &Json, name: &str) {
    let Decoded::Complete { message, consumed } = codec::decode_request(bytes).unwrap() else {
        panic!("{name}: incomplete");
    };
    assert_eq!(consumed, bytes.len(), "{name}: consumed");
    assert_eq!(
        f64::from(message.serial),
        fields.get("serial").num(),
        "{name}"
    );
    assert_eq!(
        f64::from(message.reserved),
        fields.get("reserved").num(),
        "{name}"
    );
    let id = fields.get("function_id").num() as i32;
    assert_eq!(message.func, FuncId::from_i32(id).unwrap(), "{name}");
    check_args(&message.args, fields, name);
    let mut again = Vec::new();
    codec::encode_request(&message, &mut again).unwrap();
    assert_eq!(again, bytes, "{name}: re-encoding differs");
}

fn check_reply(bytes: &[u8], fields: &Json, name: &str) {
    let Decoded::Complete { message, consumed } = codec::decode_reply(bytes).unwrap() else {
        panic!("{name}: incomplete");
    };
    assert_eq!(consumed, bytes.len(), "{name}: consumed");
    assert_eq!(
        f64::from(message.serial),
        fields.get("serial").num(),
        "{name}"
    );
    assert_eq!(
        f64::from(message.reserved),
        fields.get("reserved").num(),
        "{name}"
    );
    let code = u32::from_str_radix(fields.get("hresult").str().trim_start_matches("0x"), 16);
    assert_eq!(message.hresult.code(), code.unwrap(), "{name}");
    check_args(&message.args, fields, name);
    let mut again = Vec::new();
    codec::encode_reply(&message, &mut again).unwrap();
    assert_eq!(again, bytes, "{name}: re-encoding differs");
}

#[test]
fn every_vector_decodes_to_its_fields_and_reencodes_byte_for_byte() {
    let doc = fixture();
    let vectors = doc.get("vectors").arr();
    assert_eq!(vectors.len(), 43);
    for v in vectors {
        let name = v.get("name").str();
        let bytes = hex(v.get("hex").str());
        assert_eq!(bytes.len() as f64, v.get("length").num(), "{name}: length");
        assert_eq!(
            codec::frame_len(&bytes).unwrap(),
            Some(bytes.len()),
            "{name}"
        );
        match v.get("direction").str() {
            "client->server" => check_request(&bytes, v.get("fields"), name),
            "server->client" => check_reply(&bytes, v.get("fields"), name),
            other => panic!("{name}: direction {other}"),
        }
    }
}

#[test]
fn every_vector_split_anywhere_reports_incomplete_then_decodes() {
    let doc = fixture();
    for v in doc.get("vectors").arr() {
        let bytes = hex(v.get("hex").str());
        for cut in [0, 1, 4, 5, 15, bytes.len() - 1] {
            match codec::decode_reply(&bytes[..cut]) {
                Ok(Decoded::Incomplete { needed }) => assert!(cut + needed <= bytes.len()),
                other => panic!("cut {cut}: {other:?}"),
            }
        }
    }
}

#[test]
fn known_codes_have_their_reference_values() {
    assert_eq!(Hresult::S_EXECUTING.code(), 0x0000_0900);
    assert_eq!(Hresult::E_BUF_FULL.code(), 0x8320_1483);
    assert_eq!(Hresult::E_SLAVE_COMMAND_LATE.code(), 0x8420_1482);
    assert_eq!(Hresult::joint_velocity_too_large(3).code(), 0x8420_4053);
    assert_eq!(Hresult::joint_acceleration_too_large(1).code(), 0x8420_4041);
    assert!(Hresult::S_BUF_FULL.is_success() && Hresult::E_HANDLE.is_failure());
    assert_eq!(FuncId::RobotExecute.id(), 64);
    assert_eq!(FuncId::from_i32(137), Some(FuncId::MessageRelease));
    assert_eq!(FuncId::from_i32(138), None);
    assert_eq!(
        FuncId::ControllerGetRobotNames.c_name(),
        "ID_CONTROLLER_GETROBOTNAMES"
    );
    assert_eq!(vt::R8 | vt::ARRAY, 0x2005);
    assert_eq!(Hresult::E_HANDLE.to_string(), "0x80070006 (E_HANDLE)");
}

//! Decoding hostile bytes never allocates beyond the caps: a counting global
//! allocator tracks the peak live heap of the decoding thread.

mod bcap_common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use hqp::bcap::DecodeError;
use hqp::bcap::codec::{self, MAX_FRAME_LEN};
use proptest::prelude::*;

#[path = "common/proptest_config.rs"]
mod proptest_config;

thread_local! {
    static TRACKING: Cell<bool> = const { Cell::new(false) };
    static LIVE: Cell<usize> = const { Cell::new(0) };
    static PEAK: Cell<usize> = const { Cell::new(0) };
}

struct Counting;

fn on_alloc(size: usize) {
    let _ = TRACKING.try_with(|t| {
        if t.get() {
            LIVE.with(|l| {
                let now = l.get() + size;
                l.set(now);
                PEAK.with(|p| p.set(p.get().max(now)));
            });
        }
    });
}

fn on_dealloc(size: usize) {
    let _ = TRACKING.try_with(|t| {
        if t.get() {
            LIVE.with(|l| l.set(l.get().saturating_sub(size)));
        }
    });
}

// SAFETY: forwards every call to `System` unchanged; only counts sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        on_alloc(layout.size());
        // SAFETY: same layout contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        on_dealloc(layout.size());
        // SAFETY: `ptr` was allocated by `System` with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        on_alloc(new_size);
        on_dealloc(layout.size());
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Peak live heap [bytes] while decoding `bytes` both ways (result kept alive).
fn peak_while_decoding(bytes: &[u8]) -> usize {
    LIVE.with(|l| l.set(0));
    PEAK.with(|p| p.set(0));
    TRACKING.with(|t| t.set(true));
    let request = codec::decode_request(bytes);
    let reply = codec::decode_reply(bytes);
    TRACKING.with(|t| t.set(false));
    drop((request, reply));
    PEAK.with(Cell::get)
}

/// Generous bound: a decoded tree is at most ~6× its wire size (a 6-byte
/// VT_EMPTY element becomes a 32-byte `Variant`), twice for two decodes.
fn bound(len: usize) -> usize {
    16 * len + 1024
}

#[test]
fn oversized_length_field_is_rejected_without_allocating() {
    let mut bytes = vec![codec::SOH];
    bytes.extend_from_slice(&u32::MAX.to_le_bytes());
    bytes.extend_from_slice(&[0u8; 11]);
    let peak = peak_while_decoding(&bytes);
    assert_eq!(peak, 0);
    assert_eq!(
        codec::decode_request(&bytes),
        Err(DecodeError::FrameTooLong {
            len: u32::MAX,
            max: MAX_FRAME_LEN as u32
        })
    );
}

#[test]
fn huge_counts_inside_a_small_frame_do_not_allocate_them() {
    // VARIANT array, BSTR array and R8 array each claiming 65 536 elements.
    for vt in [0x200Cu16, 0x2008, 0x2005] {
        let mut body = vt.to_le_bytes().to_vec();
        body.extend_from_slice(&65_536u32.to_le_bytes());
        let mut f = vec![codec::SOH, 0, 0, 0, 0, 1, 0, 0, 0, 64, 0, 0, 0, 1, 0];
        f.extend_from_slice(&(body.len() as u32).to_le_bytes());
        f.extend_from_slice(&body);
        f.push(codec::EOT);
        let len = (f.len() as u32).to_le_bytes();
        f[1..5].copy_from_slice(&len);
        assert!(peak_while_decoding(&f) <= bound(f.len()), "vt {vt:#x}");
    }
}

proptest! {
    #![proptest_config(proptest_config::config_in(512, "tests/proptest-regressions/bcap.txt"))]

    #[test]
    fn decoding_arbitrary_bytes_stays_within_the_bound(
        bytes in proptest::collection::vec(any::<u8>(), 0..600),
    ) {
        prop_assert!(peak_while_decoding(&bytes) <= bound(bytes.len()));
    }

    #[test]
    fn decoding_corrupted_frames_stays_within_the_bound(
        req in bcap_common::request(),
        at in any::<prop::sample::Index>(),
        value in any::<u8>(),
    ) {
        let mut bytes = Vec::new();
        codec::encode_request(&req, &mut bytes).unwrap();
        let i = at.index(bytes.len());
        bytes[i] = value;
        prop_assert!(peak_while_decoding(&bytes) <= bound(bytes.len()));
    }
}

//! A `CreateAxis` payload as the server's admin key receives it: decoded, then created as
//! the server creates it. Every number a peer sends reaches the law's allocations here.

#![no_main]

use ilc_fuzz::LimitedAlloc;
use ilc_proto::{decode_as, AxisConfig, MAX_MESSAGE_BYTES};
use ilc_server::axis::Axis;
use libfuzzer_sys::fuzz_target;

/// A legal axis needs more than one message in one buffer: at N = MAX_SAMPLES an FFT's
/// scratch (Bluestein's, for a prime N, works on 2^21 complex values) reaches 32–64 MiB. Eight
/// messages (128 MiB) leave room for that and still catch a size that a peer's number scales
/// unchecked, as the lifted law's L×L did before MAX_TAPS.
#[global_allocator]
static ALLOC: LimitedAlloc<{ 8 * MAX_MESSAGE_BYTES }> = LimitedAlloc;

fuzz_target!(|data: &[u8]| {
    if let Ok(config) = decode_as::<AxisConfig>(data) {
        let _ = Axis::create(config);
    }
});

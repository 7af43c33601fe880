//! The repro study's scenario TOML (`ilc-repro --scenario FILE`), parsed and validated.

#![no_main]

use std::path::Path;

use ilc_fuzz::LimitedAlloc;
use ilc_proto::MAX_MESSAGE_BYTES;
use ilc_repro::scenario::Scenario;
use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOC: LimitedAlloc<MAX_MESSAGE_BYTES> = LimitedAlloc;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        // Relative CSV paths are only joined here; the file is read later, by settings().
        let _ = Scenario::from_toml(text, Path::new("/nonexistent"));
    }
});

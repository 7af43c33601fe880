//! What every fuzz target shares: a global allocator that refuses to let any one allocation
//! grow past a limit, [`MAX_MESSAGE_BYTES`](ilc_proto::MAX_MESSAGE_BYTES) for the decoder
//! and the parsers.
//!
//! Decoding a payload or parsing a file never needs a single buffer larger than a whole
//! payload, so an allocation above it means the code trusted a length or count it read.
//! libFuzzer only sees crashes, so the allocator aborts; the abort saves the input as a crash
//! file.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::io::Write;

/// [`System`], with every request checked against `MAX` bytes first. Each target installs it
/// with `#[global_allocator] static A: LimitedAlloc<MAX_MESSAGE_BYTES> = LimitedAlloc;`.
pub struct LimitedAlloc<const MAX: usize>;

thread_local! {
    /// Set while an over-limit request is being reported, so the report's own (small)
    /// allocations pass straight through.
    static REPORTING: Cell<bool> = const { Cell::new(false) };
}

/// Aborts, with the size and a backtrace on stderr, if `size` is over `max`.
fn check(size: usize, max: usize) {
    if size <= max || REPORTING.with(Cell::get) {
        return;
    }
    REPORTING.with(|r| r.set(true));
    let trace = std::backtrace::Backtrace::force_capture();
    let _ = writeln!(
        std::io::stderr(),
        "over-limit allocation: {size} bytes asked for, the limit is {max}\n{trace}"
    );
    std::process::abort();
}

// SAFETY: every call is forwarded unchanged to `System`; `check` either returns or aborts.
unsafe impl<const MAX: usize> GlobalAlloc for LimitedAlloc<MAX> {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        check(layout.size(), MAX);
        System.alloc(layout)
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        check(layout.size(), MAX);
        System.alloc_zeroed(layout)
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        check(new_size, MAX);
        System.realloc(ptr, layout, new_size)
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ilc_proto::MAX_MESSAGE_BYTES;
    use std::os::unix::process::ExitStatusExt;
    use std::process::Command;
    // The instrumented code's coverage hooks are libFuzzer's.
    use libfuzzer_sys as _;

    #[global_allocator]
    static ALLOC: LimitedAlloc<MAX_MESSAGE_BYTES> = LimitedAlloc;

    /// Set in the child process this test starts, which then asks for too much.
    const CHILD: &str = "ILC_FUZZ_ALLOC_CHILD";

    #[test]
    fn allocation_above_the_limit_aborts_and_says_so() {
        if std::env::var_os(CHILD).is_some() {
            std::hint::black_box(Vec::<u8>::with_capacity(MAX_MESSAGE_BYTES));
            eprintln!("at the limit: allowed");
            std::hint::black_box(Vec::<u8>::with_capacity(MAX_MESSAGE_BYTES + 1));
            unreachable!("an allocation above the limit was made");
        }
        let out = Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "tests::allocation_above_the_limit_aborts_and_says_so",
                "--nocapture",
            ])
            .env(CHILD, "1")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.signal(), Some(6), "not SIGABRT: {stderr}");
        assert!(stderr.contains("at the limit: allowed"), "{stderr}");
        assert!(
            stderr.contains(&format!(
                "over-limit allocation: {} bytes asked for, the limit is {MAX_MESSAGE_BYTES}",
                MAX_MESSAGE_BYTES + 1
            )),
            "{stderr}"
        );
    }
}

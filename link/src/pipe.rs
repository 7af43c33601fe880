//! A closed stdout (`ilc-client history --csv | head -1`) ends a binary quietly.
//!
//! Rust ignores SIGPIPE, so a write to a closed pipe is an error, and `println!` turns that
//! error into a panic ("failed printing to stdout: Broken pipe", exit 101). Restoring SIGPIPE's
//! default would also kill a bridge whose drive program closed its stdin, where an error naming
//! the drive is wanted; so instead this panic hook ends the process with the conventional 141
//! (128 + SIGPIPE) when, and only when, the panic is that failed print.

use std::panic;

/// What `std::io::stdio` panics with when `print!` fails.
const FAILED_PRINT: &str = "failed printing to stdout";

/// Exit status of a process ended by SIGPIPE, as shells report it.
pub const CLOSED_PIPE_EXIT: i32 = 141;

/// Installs the hook, keeping the previous one for every other panic.
pub fn quiet_on_closed_stdout() {
    let previous = panic::take_hook();
    panic::set_hook(Box::new(move |info| {
        if is_closed_stdout(panic_message(info)) {
            std::process::exit(CLOSED_PIPE_EXIT);
        }
        previous(info);
    }));
}

fn panic_message<'a>(info: &'a panic::PanicHookInfo<'_>) -> &'a str {
    let payload = info.payload();
    payload
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| payload.downcast_ref::<&str>().copied())
        .unwrap_or("")
}

fn is_closed_stdout(message: &str) -> bool {
    message.starts_with(FAILED_PRINT) && message.contains("Broken pipe")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_failed_print_to_a_closed_pipe_is_quiet() {
        assert!(is_closed_stdout(
            "failed printing to stdout: Broken pipe (os error 32)"
        ));
        assert!(!is_closed_stdout(
            "failed printing to stdout: No space left on device (os error 28)"
        ));
        assert!(!is_closed_stdout("Broken pipe writing to the drive"));
    }
}

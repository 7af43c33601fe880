//! SIGINT and SIGTERM for every long-running binary (the server, the router).
//!
//! The handlers are installed when [`armed`] returns, not when its future is first awaited:
//! a binary arms them before it prints that it listens, so a supervisor (or a test) that
//! stops it the moment it says so gets a clean shutdown instead of the default SIGTERM death,
//! which skips the final commit and leaves an unclean store.

use std::future::Future;

/// A future that ends at the first SIGINT or SIGTERM after this call.
pub fn armed() -> std::io::Result<impl Future<Output = ()>> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate())?;
    let mut int = signal(SignalKind::interrupt())?;
    Ok(async move {
        tokio::select! {
            _ = int.recv() => {}
            _ = term.recv() => {}
        }
    })
}

#[cfg(test)]
mod tests {
    /// A SIGTERM raised after arming, before the future is awaited, ends it (and does not
    /// kill the test process).
    #[tokio::test(flavor = "multi_thread")]
    async fn a_signal_before_the_wait_is_caught() {
        let stop = super::armed().unwrap();
        std::process::Command::new("kill")
            .args(["-TERM", &std::process::id().to_string()])
            .status()
            .unwrap();
        tokio::time::timeout(std::time::Duration::from_secs(10), stop)
            .await
            .expect("the SIGTERM ended the wait");
    }
}

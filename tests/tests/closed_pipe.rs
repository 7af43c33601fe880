//! A command whose stdout is closed under it (`| head -1`) ends quietly: exit 141 (as a shell
//! reports a SIGPIPE death) and no panic on stderr, in every binary that prints a table.

use std::process::{Command, Stdio};
use std::time::Duration;

use ilc_tests::Rig;

/// Runs `cmd` with a stdout pipe whose reading end is already closed.
fn into_closed_pipe(mut cmd: Command) -> (Option<i32>, String) {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .stdin(Stdio::null())
        .spawn()
        .expect("the binary starts");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("the binary ends");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn a_closed_stdout_ends_the_client_quietly() {
    let rig = Rig::new(&ilc_tests::axis_toml("x", "ag-mfiic", 64)).unwrap();
    let _server = rig.start_server().unwrap();
    let plant = rig.command(
        "ilc-plant-sim",
        &["sim", "--axis", "x", "--noise", "0", "--trials", "3"],
    );
    let out = ilc_tests::run(plant, Duration::from_secs(60)).unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for args in [
        &["status"][..],
        &["history", "--axis", "x", "--csv"],
        &["signals", "--axis", "x", "--trial", "1"],
    ] {
        let (code, stderr) = into_closed_pipe(rig.command("ilc-client", args));
        assert_eq!(code, Some(141), "ilc-client {args:?}: {stderr}");
        assert!(
            !stderr.contains("panicked"),
            "ilc-client {args:?}: {stderr}"
        );
    }
}

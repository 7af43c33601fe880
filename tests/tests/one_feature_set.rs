//! `cargo run -p ilc-server` after `cargo test --workspace` compiles nothing again.
//!
//! Cargo resolves features per command, and a dependency whose features differ is compiled
//! again with everything above it: zenoh and its 300-odd crates, minutes on two cores. So every
//! package in zenoh's dependency closure must have the same features in each binary's own
//! build as in the workspace's test build; workspace-hack/Cargo.toml evens them out. This reads
//! cargo's own resolution (`cargo tree`), which is what a build would compile; and then asks
//! cargo itself, running the README's next commands after the test build: they must find
//! every crate fresh (ilc-proto's `samples` feature is on by default for that).

use std::collections::{BTreeMap, BTreeSet};

/// The binaries the README runs by `cargo run -p`/`cargo install --path`, each with zenoh.
const BINARIES: [&str; 5] = [
    "ilc-server",
    "ilc-plant-sim",
    "ilc-client",
    "ilc-demo",
    "ilc-router",
];

/// `cargo tree ARGS` with one `name version [features]` line per package, no duplicates.
fn tree(args: &[&str]) -> String {
    let out = ilc_tests::outer_cargo()
        .arg("tree")
        .args(args)
        .args(["--locked", "--prefix", "none", "-f", "{p} [{f}]"])
        .current_dir(ilc_tests::workspace_root())
        .output()
        .expect("cargo tree starts");
    assert!(
        out.status.success(),
        "cargo tree {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// (name, version) → features, merged over a package's lines.
fn features(tree: &str) -> BTreeMap<(String, String), BTreeSet<String>> {
    let mut all: BTreeMap<(String, String), BTreeSet<String>> = BTreeMap::new();
    for line in tree.lines() {
        let mut words = line.split_whitespace();
        let (Some(name), Some(version)) = (words.next(), words.next()) else {
            continue;
        };
        let (Some(open), Some(close)) = (line.rfind('['), line.rfind(']')) else {
            continue;
        };
        let entry = all.entry((name.into(), version.into())).or_default();
        entry.extend(
            line[open + 1..close]
                .split(',')
                .filter(|f| !f.is_empty())
                .map(str::to_string),
        );
    }
    all
}

#[test]
fn each_binary_builds_zenoh_with_the_features_of_the_test_build() {
    let tested = features(&tree(&["--workspace", "-e", "normal,build,dev"]));
    let zenoh: BTreeSet<(String, String)> = features(&tree(&["-p", "zenoh", "-e", "normal,build"]))
        .into_keys()
        .collect();
    assert!(zenoh.len() > 100, "zenoh's closure looks wrong: {zenoh:?}");
    for binary in BINARIES {
        let own = features(&tree(&["-p", binary, "-e", "normal,build"]));
        let differ: Vec<String> = own
            .iter()
            .filter(|(package, _)| zenoh.contains(*package))
            .filter(|(package, f)| tested.get(*package) != Some(*f))
            .map(|((name, version), f)| {
                format!(
                    "{name} {version}: {f:?} vs {:?}",
                    tested.get(&(name.clone(), version.clone()))
                )
            })
            .collect();
        assert!(
            differ.is_empty(),
            "`cargo build -p {binary}` would compile these again with other features than \
             `cargo test --workspace` (add them to workspace-hack/Cargo.toml):\n{}",
            differ.join("\n")
        );
    }
}

/// The crates that `cargo ARGS -v` compiled (rather than found fresh).
fn compiled_by(args: &[&str]) -> Vec<String> {
    let out = ilc_tests::outer_cargo()
        .args(args)
        .arg("-v")
        .current_dir(ilc_tests::workspace_root())
        .output()
        .expect("cargo starts");
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "cargo {args:?}: {log}");
    log.lines()
        .filter_map(|l| l.trim_start().strip_prefix("Compiling "))
        .map(str::to_string)
        .collect()
}

#[test]
fn the_readmes_next_cargo_commands_compile_nothing_again() {
    // The test build, as `cargo test --workspace` made it.
    ilc_tests::binary("ilc-server");
    for args in [
        &["test", "--workspace", "--no-run"][..],
        &["build", "-p", "ilc-server"],
        &["build", "-p", "ilc-plant-sim"],
    ] {
        let compiled = compiled_by(args);
        assert!(
            compiled.is_empty(),
            "`cargo {}` after the test build compiled {compiled:?} again",
            args.join(" ")
        );
    }
}

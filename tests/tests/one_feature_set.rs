//! `cargo run -p ilc-server` after `cargo test --workspace` compiles none of zenoh again.
//!
//! Cargo resolves features per command, and a dependency whose features differ is compiled
//! again with everything above it: zenoh and its 300-odd crates, minutes on two cores. So every
//! package in zenoh's dependency closure must have the same features in each binary's own
//! build as in the workspace's test build; workspace-hack/Cargo.toml evens them out. This reads
//! cargo's own resolution (`cargo tree`), which is what a build would compile.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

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
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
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

//! Empty: cargo considers a package's `[build-dependencies]` only when it has a build script,
//! and those in Cargo.toml even out the features that proc-macros share.
fn main() {}

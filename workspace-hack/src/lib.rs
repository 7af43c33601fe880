//! Nothing to use: this crate exists for its `Cargo.toml`, which turns on, in every build, the
//! features of shared dependencies that only some commands would otherwise ask for.

//! Prints every sample message with its encoding as JSON, for another language's codec
//! tests: `cargo run -p ilc-proto --features samples --example wire_samples > samples.json`.

fn main() {
    println!("{}", ilc_proto::samples::json());
}

//! One law through all three front ends: the server's TOML, `ilc-client axis create` flags and
//! a repro scenario give the same resolved spec, and refuse the same contradiction alike.

use std::path::Path;

use clap::Parser;
use ilc_client::axis::{build_config, AxisFlags};
use ilc_proto::LawSpec;
use ilc_repro::scenario::{law_spec, Scenario};
use ilc_server::ServerConfig;

#[derive(Parser)]
struct AxisCreate {
    #[command(flatten)]
    flags: AxisFlags,
}

const CHIRP: &str =
    "{ kind = \"chirp\", amplitude = 1.0, f0 = 0.0, f1 = 100.0, n = 2000, sample_period = 0.001 }";

fn from_server(law: &str) -> Result<LawSpec, String> {
    let text =
        format!("state_dir = \"s\"\n[[axis]]\nid = \"x\"\nlaw = {law}\nreference = {CHIRP}\n");
    Ok(ServerConfig::parse(&text, Path::new("."))?
        .axes
        .remove(0)
        .law)
}

fn from_client(flags: &[&str]) -> Result<LawSpec, String> {
    let mut args = vec!["axis-create", "--id", "x"];
    args.extend_from_slice(flags);
    let flags = AxisCreate::try_parse_from(args)
        .map_err(|e| e.to_string())?
        .flags;
    Ok(build_config(&flags.params())
        .map_err(|e| e.to_string())?
        .law)
}

fn from_scenario(law: &str) -> Result<LawSpec, String> {
    let paper = include_str!("../../repro/scenarios/paper.toml");
    let start = paper.find("laws = [").expect("paper.toml lists laws");
    let end = start + paper[start..].find("\n]\n").expect("the list ends") + 3;
    let text = format!("{}laws = [{law}]\n{}", &paper[..start], &paper[end..]);
    let scenario = Scenario::from_toml(&text, Path::new(".")).map_err(|e| e.to_string())?;
    law_spec(&scenario.laws[0], 0.1, 2000).map_err(|e| format!("{:#}", anyhow::Error::new(e)))
}

#[test]
fn one_law_resolves_to_one_spec_through_every_front_end() {
    let server = from_server(
        "{ preset = \"ag-frf\", name = \"frf-slow\", forgetting = 0.95, alpha = 0.7, floor = 0.01, threshold_rel = 1e-6 }",
    )
    .unwrap();
    let client = from_client(&[
        "--preset",
        "ag-frf",
        "--law-name",
        "frf-slow",
        "--forgetting",
        "0.95",
        "--alpha",
        "0.7",
        "--floor",
        "0.01",
        "--threshold-rel",
        "1e-6",
    ])
    .unwrap();
    let scenario = from_scenario(
        "{ preset = \"ag-frf\", name = \"frf-slow\", forgetting = 0.95, alpha = 0.7, floor = 0.01, threshold_rel = 1e-6 }",
    )
    .unwrap();
    assert_eq!(server, client);
    assert_eq!(server, scenario);
    let LawSpec::Frf(spec) = &server else {
        panic!("ag-frf is an frf law: {server:?}")
    };
    assert_eq!((spec.name.as_str(), spec.forgetting), ("frf-slow", 0.95));
    assert_eq!(spec.gain.floor, 0.01);

    // A custom law of the inversion family, with an absolute ε.
    let custom = "{ name = \"mine\", family = \"inversion\", schedule = \"constant\", gain = 0.5, eps = 2.0 }";
    let client = from_client(&[
        "--law-name",
        "mine",
        "--family",
        "inversion",
        "--schedule",
        "constant",
        "--gain",
        "0.5",
        "--eps",
        "2.0",
    ])
    .unwrap();
    assert_eq!(from_server(custom).unwrap(), client);
    assert_eq!(from_scenario(custom).unwrap(), client);
}

#[test]
fn every_front_end_refuses_the_same_contradiction_naming_the_field() {
    let server = from_server("{ preset = \"ag-mfiic\", forgetting = 0.9 }").unwrap_err();
    let client = from_client(&["--preset", "ag-mfiic", "--forgetting", "0.9"]).unwrap_err();
    let scenario = from_scenario("{ name = \"ag-mfiic\", forgetting = 0.9 }").unwrap_err();
    for message in [server, client, scenario] {
        assert!(
            message.contains("forgetting") && message.contains("frf"),
            "{message}"
        );
    }
}

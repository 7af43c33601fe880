//! What a legitimate admin may ask for is bounded: each excess is refused, naming the setting,
//! before anything is allocated.

use ilc_core::law::grammar::{resolve, Context, LawParams};
use ilc_core::law::{build, MAX_LAW_NAME_LEN};
use ilc_core::reference::samples;
use ilc_proto::{ReferenceSpec, SweepEnd};

fn chirp(n: usize, f1: f64) -> ReferenceSpec {
    ReferenceSpec::Chirp {
        amplitude: 1.0,
        f0: 0.0,
        f1,
        n,
        sample_period: 1e-3,
        sweep_end: SweepEnd::TrialEnd,
    }
}

#[test]
fn a_huge_chirp_is_refused_before_its_samples_exist() {
    // 2^37 samples would be 1 TiB; 2^64 − 1 overflows any capacity.
    for n in [1usize << 37, usize::MAX] {
        let err = samples(&chirp(n, 100.0)).unwrap_err().to_string();
        assert!(err.contains("more than the limit"), "{err}");
    }
}

#[test]
fn frequencies_outside_the_range_are_refused() {
    for f1 in [-1.0, 2e6] {
        let err = samples(&chirp(16, f1)).unwrap_err().to_string();
        assert!(err.contains("f1"), "{err}");
    }
    assert_eq!(samples(&chirp(16, 10_000.0)).unwrap().len(), 16);
}

fn refusal(params: LawParams) -> String {
    resolve(&params, &Context::default())
        .unwrap_err()
        .to_string()
}

#[test]
fn gains_floors_and_names_beyond_their_caps_are_refused() {
    let base = || LawParams::preset("mfiic");
    let err = refusal(LawParams {
        gain: Some(1e300),
        ..base()
    });
    assert!(err.contains("constant gain"), "{err}");
    let err = refusal(LawParams {
        floor: Some(2.0),
        ..base()
    });
    assert!(err.contains("floor"), "{err}");
    let err = refusal(LawParams {
        name: Some("x".repeat(100_000)),
        preset: None,
        ..LawParams::preset("mfiic")
    });
    assert!(err.contains("name"), "{err}");
    assert!(resolve(
        &LawParams {
            gain: Some(2.0),
            floor: Some(1.0),
            ..base()
        },
        &Context::default()
    )
    .is_ok());
}

#[test]
fn a_spec_from_the_wire_is_checked_as_well() {
    // A CreateAxis carries a resolved spec, which a peer can write by hand.
    let mut spec = ilc_core::law::grammar::preset("ag-frf").unwrap();
    if let ilc_proto::LawSpec::Frf(s) = &mut spec {
        s.name = "n".repeat(MAX_LAW_NAME_LEN + 1);
    }
    let r = samples(&chirp(16, 10.0)).unwrap();
    let err = build(&spec, &r).err().unwrap().to_string();
    assert!(err.contains("name"), "{err}");
}

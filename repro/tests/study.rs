//! The study itself, shortened to 300 trials (E3 over trials 101–300), one seed.

use std::sync::OnceLock;

use ilc_proto::StageBounds;
use ilc_repro::metrics::Mrms;
use ilc_repro::scenario::Scenario;
use ilc_repro::study::{lowest_e3_counts, noise_seed, run_study, Study};
use ilc_repro::{figures, output, tables};

/// The paper's three laws (AG-FRF is ours, and the claim under test is the paper's).
fn paper_laws() -> Vec<String> {
    ["mfiic", "nliic", "ag-mfiic"].map(String::from).to_vec()
}

fn short_study() -> &'static Study {
    static STUDY: OnceLock<Study> = OnceLock::new();
    STUDY.get_or_init(|| {
        let mut s = Scenario::paper();
        s.set_trials(300).unwrap();
        s.select_laws(&paper_laws()).unwrap();
        run_study(&s, &|_| {}).unwrap()
    })
}

#[test]
fn ag_mfiic_has_the_lowest_e3_in_at_least_10_of_12_settings() {
    let rows = short_study().rows();
    assert_eq!(rows.len(), 36);
    let counts = lowest_e3_counts(&rows);
    let ag = counts.iter().find(|(n, _)| n == "ag-mfiic").unwrap().1;
    assert!(ag >= 10, "{counts:?}");
    assert_eq!(counts.iter().map(|(_, c)| c).sum::<usize>(), 12);
}

#[test]
fn ag_mfiic_settles_near_the_noise_floor_at_low_noise() {
    // The measured error includes the noise, so E3 ≥ ≈A; on the 100 Hz chirp, whose energy
    // sits in few bins far above the noise, the clean error is far below it. (The aliased
    // chirps spread theirs over every bin, closer to the noise.)
    for row in short_study().rows() {
        if row.law == "ag-mfiic" && row.freq_hz == 100.0 && row.noise_std <= 0.1 {
            let Mrms {
                e3, e3_noise_free, ..
            } = row.spread.mean;
            let a = row.noise_std;
            assert!(e3 > 0.98 * a && e3 < 1.15 * a, "{row:?}");
            assert!(e3_noise_free < 0.5 * a, "{row:?}");
        }
    }
}

#[test]
fn every_law_of_a_setting_sees_the_same_noise_and_settings_differ() {
    let study = short_study();
    let seed_of = |s, l| study.seed_runs(s, l)[0].noise_seed;
    for s in 0..study.settings.len() {
        let setting = &study.settings[s];
        let expect = noise_seed(0, 0, setting.freq_hz, setting.noise_std);
        for l in 0..study.laws.len() {
            assert_eq!(seed_of(s, l), expect);
        }
    }
    let mut seeds: Vec<u64> = (0..study.settings.len()).map(|s| seed_of(s, 0)).collect();
    seeds.sort_unstable();
    seeds.dedup();
    assert_eq!(seeds.len(), study.settings.len());
}

#[test]
fn a_setting_run_alone_reproduces_its_runs_in_the_full_study() {
    let study = short_study();
    let mut one = Scenario::paper();
    one.set_trials(300).unwrap();
    one.select_laws(&paper_laws()).unwrap();
    one.noise_std = vec![0.5];
    if let ilc_repro::scenario::ReferenceSource::Chirp { f1, .. } = &mut one.reference {
        *f1 = vec![1000.0];
    }
    let alone = run_study(&one, &|_| {}).unwrap();
    let s = study
        .settings
        .iter()
        .position(|s| s.freq_hz == 1000.0 && s.noise_std == 0.5)
        .unwrap();
    for l in 0..study.laws.len() {
        assert_eq!(alone.seed_runs(0, l)[0].run, study.seed_runs(s, l)[0].run);
    }
}

#[test]
fn seeds_give_a_mean_and_a_spread() {
    let mut s = Scenario::paper();
    s.stages = StageBounds {
        e1: (1, 10),
        e2: (11, 20),
        e3: (21, 40),
    };
    s.set_trials(40).unwrap();
    s.seeds = 3;
    s.noise_std = vec![0.5];
    if let ilc_repro::scenario::ReferenceSource::Chirp { f1, .. } = &mut s.reference {
        *f1 = vec![100.0];
    }
    let done = std::sync::atomic::AtomicU64::new(0);
    let study = run_study(&s, &|t| {
        done.fetch_add(t, std::sync::atomic::Ordering::Relaxed);
    })
    .unwrap();
    let laws = s.laws.len() as u64;
    assert_eq!(
        done.into_inner(),
        3 * laws * 40,
        "progress counts every trial"
    );
    for row in study.rows() {
        assert_eq!(row.per_seed.len(), 3);
        let mean = row.per_seed.iter().map(|m| m.e3).sum::<f64>() / 3.0;
        assert!((row.spread.mean.e3 - mean).abs() < 1e-12);
        assert!(row.spread.std.e3 > 0.0, "different seeds, different noise");
    }
}

#[test]
fn files_tables_and_figures_are_written() {
    let study = short_study();
    let dir = tempfile::tempdir().unwrap();
    let rows = study.rows();
    let csvs = output::write_csvs(study, &rows, dir.path()).unwrap();
    let figs = figures::write_figures(study, dir.path()).unwrap();
    assert_eq!(csvs.len(), 4);
    assert_eq!(figs.len(), 6, "rms and gains for each of 3 chirps");

    let mrms = std::fs::read_to_string(dir.path().join("mrms.csv")).unwrap();
    let mut lines = mrms.lines();
    assert_eq!(
        lines.next(),
        Some("freq_hz,noise_std,law,e1,e2,e3,e3_noise_free")
    );
    let body: Vec<&str> = lines.collect();
    assert_eq!(body.len(), 36);
    assert!(body.iter().any(|l| l.starts_with("10000,0.02,ag-mfiic,")));
    assert!(body.iter().any(|l| l.starts_with("100,1,nliic,")));

    let rms = std::fs::read_to_string(dir.path().join("rms.csv")).unwrap();
    assert_eq!(rms.lines().count(), 1 + 36 * 300);
    let svg = std::fs::read_to_string(dir.path().join("rms_f1000.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("A = 0.5") && svg.contains("ag-mfiic"));

    let text = tables::render(study);
    assert!(
        text.contains("chirp to 100 Hz") && text.contains("ag-mfiic"),
        "{text}"
    );
    assert!(text.contains("of 12"), "{text}");
}

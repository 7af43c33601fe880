//! The paper's published M-RMS errors, transcribed from its Tables 1–3 (section 4.2: chirp
//! f1 = 100, 1000 and 10000 Hz), for comparison with ours.
//!
//! Note: the A = 0.02 columns of Table 1 and Table 2 carry identical E2 and E3 values in the
//! paper; they are transcribed as printed.

use crate::scenario::{ReferenceSource, Scenario, PAPER_F1_HZ, PAPER_NOISE_STD};

/// Column order within each noise level, as printed: AG-MFIIC, MFIIC, NLIIC.
const LAWS: [&str; 3] = ["ag-mfiic", "mfiic", "nliic"];

#[rustfmt::skip]
/// `TABLES[t][stage][3·a + law]`: table t (by f1), stage E1–E3, noise level a, law as in LAWS.
const TABLES: [[[f64; 12]; 3]; 3] = [
    // Table 1: f1 = 100 Hz.
    [
        [0.1279, 0.1226, 0.1913, 0.2019, 0.2073, 0.2499, 0.6702, 0.6774, 0.6267, 1.2331, 1.3647, 1.1405],
        [0.0207, 0.0226, 0.0226, 0.1014, 0.1126, 0.1108, 0.5061, 0.6262, 0.5543, 1.0688, 1.4151, 1.1370],
        [0.0203, 0.0226, 0.0224, 0.1006, 0.1121, 0.1112, 0.5027, 0.6225, 0.5515, 1.0741, 1.4108, 1.1948],
    ],
    // Table 2: f1 = 1000 Hz.
    [
        [0.2306, 0.2253, 0.2941, 0.3930, 0.3664, 0.6379, 0.8354, 1.1252, 0.8413, 1.2969, 1.2897, 1.2397],
        [0.0207, 0.0226, 0.0226, 0.1361, 0.1726, 0.5223, 0.7998, 1.1138, 0.8214, 1.2218, 1.4831, 1.2311],
        [0.0203, 0.0226, 0.0224, 0.1273, 0.1830, 0.4749, 0.7984, 1.1831, 0.8422, 1.2307, 1.4513, 1.2289],
    ],
    // Table 3: f1 = 10000 Hz.
    [
        [0.3351, 0.1506, 0.6355, 0.2893, 0.2561, 0.6450, 0.7054, 0.6695, 0.8186, 1.2025, 1.1992, 1.1970],
        [0.0330, 0.0216, 0.2815, 0.1033, 0.1059, 0.3596, 0.5306, 0.5438, 0.7606, 1.1026, 1.1534, 1.1780],
        [0.0207, 0.0216, 0.0216, 0.1013, 0.1057, 0.1473, 0.5264, 0.5453, 0.7538, 1.0957, 1.2674, 1.1709],
    ],
];

/// The paper's E1, E2, E3 for chirp end frequency `f1_hz`, noise level `noise_std` and `law`,
/// if the paper reports that combination.
pub fn mrms(f1_hz: f64, noise_std: f64, law: &str) -> Option<[f64; 3]> {
    let t = PAPER_F1_HZ.iter().position(|f| *f == f1_hz)?;
    let a = PAPER_NOISE_STD.iter().position(|v| *v == noise_std)?;
    let l = LAWS.iter().position(|n| *n == law)?;
    let col = 3 * a + l;
    Some([TABLES[t][0][col], TABLES[t][1][col], TABLES[t][2][col]])
}

/// Whether `scenario` runs the paper's setup (plant, mode, chirp shape, stages), so that
/// its settings can be set beside the paper's tables.
pub fn comparable(scenario: &Scenario) -> bool {
    let paper = Scenario::paper();
    let same_chirp = match (&scenario.reference, &paper.reference) {
        (
            ReferenceSource::Chirp {
                amplitude,
                f0,
                n,
                sample_period,
                ..
            },
            ReferenceSource::Chirp {
                amplitude: pa,
                f0: pf0,
                n: pn,
                sample_period: pt,
                ..
            },
        ) => amplitude == pa && f0 == pf0 && n == pn && sample_period == pt,
        _ => false,
    };
    same_chirp
        && scenario.plant == paper.plant
        && scenario.mode == paper.mode
        && scenario.stages == paper.stages
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookups_pick_the_printed_cells() {
        assert_eq!(
            mrms(100.0, 0.02, "ag-mfiic"),
            Some([0.1279, 0.0207, 0.0203])
        );
        assert_eq!(mrms(1000.0, 1.0, "nliic"), Some([1.2397, 1.2311, 1.2289]));
        assert_eq!(mrms(10000.0, 0.5, "mfiic"), Some([0.6695, 0.5438, 0.5453]));
        assert_eq!(mrms(100.0, 0.3, "mfiic"), None);
        assert_eq!(mrms(100.0, 0.1, "ag-frf"), None);
    }

    #[test]
    fn the_paper_has_ag_mfiic_lowest_in_11_of_12_e3_settings() {
        let wins = PAPER_F1_HZ
            .iter()
            .flat_map(|f| PAPER_NOISE_STD.iter().map(move |a| (*f, *a)))
            .filter(|&(f, a)| {
                let e3 = |law| mrms(f, a, law).unwrap()[2];
                e3("ag-mfiic") < e3("mfiic").min(e3("nliic"))
            })
            .count();
        assert_eq!(wins, 11);
    }

    #[test]
    fn only_the_papers_setup_is_comparable() {
        let mut s = Scenario::paper();
        assert!(comparable(&s));
        s.seeds = 5;
        assert!(comparable(&s), "more seeds do not change the setup");
        s.mode = ilc_core::plant::TrialMode::Transient;
        assert!(!comparable(&s));
        let mut s = Scenario::paper();
        s.set_trials(300).unwrap();
        assert!(!comparable(&s), "E3 over 101–300 is not the paper's E3");
    }
}

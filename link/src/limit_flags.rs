//! The limit flags of `ilc-client axis create` and `axis limits` and of the plant's bridge:
//! one set, named as the `limits` table of the axis grammar (`ilc_core::axis`), so that
//! `--u-max 2` means `limits = { u_max = 2.0 }` wherever it is given.

use ilc_proto::{Boundary, Limits};

/// Every limit an input must meet, each optional. Negative values parse, so that a wrong
/// sign is refused by the limits' own check, naming the setting.
#[derive(Debug, Clone, Copy, Default, PartialEq, clap::Args)]
pub struct LimitFlags {
    /// Smallest input sample allowed
    #[arg(long, value_name = "U", allow_negative_numbers = true)]
    pub u_min: Option<f64>,
    /// Largest input sample allowed
    #[arg(long, value_name = "U", allow_negative_numbers = true)]
    pub u_max: Option<f64>,
    /// Largest |u[k+1] − u[k]| allowed within a trial
    #[arg(long, value_name = "DU", allow_negative_numbers = true)]
    pub max_slew: Option<f64>,
    /// Largest RMS of the change from one trial's input to the next
    #[arg(long, value_name = "DU", allow_negative_numbers = true)]
    pub max_change_rms: Option<f64>,
    /// How trials join, for --max-slew across the boundary: periodic (u[N−1] to u[0]) or
    /// from-rest (from --u-rest to u[0] and back from u[N−1])
    #[arg(long, value_name = "JOIN")]
    pub boundary: Option<Boundary>,
    /// The value the drive rests at between from-rest trials [default: 0]
    #[arg(long, value_name = "U", allow_negative_numbers = true)]
    pub u_rest: Option<f64>,
}

impl From<LimitFlags> for Limits {
    fn from(f: LimitFlags) -> Limits {
        Limits {
            u_min: f.u_min,
            u_max: f.u_max,
            max_slew: f.max_slew,
            max_change_rms: f.max_change_rms,
            boundary: f.boundary,
            u_rest: f.u_rest,
        }
    }
}

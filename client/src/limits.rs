//! `ilc-client axis limits` and `axis remove`: the operator's safety settings on a live axis,
//! and taking an axis out of its server.
//!
//! `axis limits` changes only the settings it is given (and those `--unset` names) and keeps
//! the rest as the server has them: a flag left out never drops a limit. The server projects
//! the current input onto the new limits at once and stores them.

use clap::{Args, ValueEnum};
use ilc_core::axis::Overlay;
use ilc_link::{LimitFlags, Link};
use ilc_proto::{AxisStatus, Guard, Limits, RemoveAxis, Runs, SetLimits};

use crate::axis::GuardFlags;
use crate::{connect, Error};

/// `axis limits`: the flags of `axis create`'s limits and guard, and settings to drop.
#[derive(Debug, Clone, Args)]
pub struct LimitsArgs {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
    #[command(flatten)]
    pub limits: LimitFlags,
    #[command(flatten)]
    pub guard: GuardFlags,
    /// Settings to remove, comma-separated (e.g. --unset max-slew,abort-rms)
    #[arg(long, value_delimiter = ',', value_name = "SETTING")]
    pub unset: Vec<Setting>,
}

/// A limit or guard setting, by its flag's name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Setting {
    UMin,
    UMax,
    MaxSlew,
    MaxChangeRms,
    Boundary,
    URest,
    DivergeFactor,
    AbortRms,
    GainDrop,
}

impl LimitsArgs {
    /// Whether the command changes anything at all.
    pub fn is_empty(&self) -> bool {
        self.limits == LimitFlags::default()
            && self.guard == GuardFlags::default()
            && self.unset.is_empty()
    }
}

/// The axis's limits and guard with the flags put over them and the `--unset` ones removed,
/// refused here (naming the setting) if the server would refuse them.
pub fn apply(current: (Limits, Guard), args: &LimitsArgs) -> Result<(Limits, Guard), Error> {
    let (f, fg) = (&args.limits, &args.guard);
    let given = [
        (Setting::UMin, f.u_min.is_some()),
        (Setting::UMax, f.u_max.is_some()),
        (Setting::MaxSlew, f.max_slew.is_some()),
        (Setting::MaxChangeRms, f.max_change_rms.is_some()),
        (Setting::Boundary, f.boundary.is_some()),
        (Setting::URest, f.u_rest.is_some()),
        (Setting::DivergeFactor, fg.diverge_factor.is_some()),
        (Setting::AbortRms, fg.abort_rms.is_some()),
        (Setting::GainDrop, fg.gain_drop.is_some()),
    ];
    for setting in &args.unset {
        if given.iter().any(|(s, set)| s == setting && *set) {
            return Err(Error::Input(format!(
                "--{} is both given and unset",
                setting
                    .to_possible_value()
                    .expect("no skipped settings")
                    .get_name()
            )));
        }
    }
    let mut l = current.0.overridden_by(Limits::from(*f));
    let mut g = current.1.overridden_by(Guard::from(*fg));
    for setting in &args.unset {
        match setting {
            Setting::UMin => l.u_min = None,
            Setting::UMax => l.u_max = None,
            Setting::MaxSlew => l.max_slew = None,
            Setting::MaxChangeRms => l.max_change_rms = None,
            Setting::Boundary => l.boundary = None,
            Setting::URest => l.u_rest = None,
            Setting::DivergeFactor => g.diverge_factor = None,
            Setting::AbortRms => g.abort_rms = None,
            Setting::GainDrop => g.gain_drop = None,
        }
    }
    ilc_core::Envelope::new(&l)?;
    ilc_core::guard::validate(&g)?;
    Ok((l, g))
}

/// Sends the new limits and guard; the reply is the axis's status with them.
pub async fn set(
    link: &Link,
    axis: &str,
    limits: Limits,
    guard: Guard,
) -> Result<AxisStatus, Error> {
    ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
    let request = SetLimits {
        axis: axis.to_string(),
        limits,
        guard,
    };
    connect::request(link, &link.keys().admin(), request.into()).await
}

/// What changed, one setting a line: `max_slew: 0.2 -> 0.05`.
pub fn changed_lines(before: &AxisStatus, after: &AxisStatus) -> String {
    let show = |v: Option<String>| v.unwrap_or_else(|| "none".into());
    let f = |v: Option<f64>| v.map(|v| v.to_string());
    let (b, a) = (
        (&before.limits, &before.guard),
        (&after.limits, &after.guard),
    );
    let rows = [
        ("u_min", f(b.0.u_min), f(a.0.u_min)),
        ("u_max", f(b.0.u_max), f(a.0.u_max)),
        ("max_slew", f(b.0.max_slew), f(a.0.max_slew)),
        (
            "max_change_rms",
            f(b.0.max_change_rms),
            f(a.0.max_change_rms),
        ),
        (
            "boundary",
            b.0.boundary.map(|v| v.to_string()),
            a.0.boundary.map(|v| v.to_string()),
        ),
        ("u_rest", f(b.0.u_rest), f(a.0.u_rest)),
        (
            "diverge_factor",
            f(b.1.diverge_factor),
            f(a.1.diverge_factor),
        ),
        ("abort_rms", f(b.1.abort_rms), f(a.1.abort_rms)),
        ("gain_drop", f(b.1.gain_drop), f(a.1.gain_drop)),
    ];
    let mut text = format!("axis {}: limits and guard set", after.id);
    let mut any = false;
    for (name, old, new) in rows {
        if old != new {
            any = true;
            text.push_str(&format!("\n  {name}: {} -> {}", show(old), show(new)));
        }
    }
    if !any {
        text.push_str(" (no change)");
    }
    text.push('\n');
    text
}

/// Whether a remove may go ahead: always from a script, only with `--yes` at a terminal.
pub fn confirm_remove(axis: &str, yes: bool, is_terminal: bool) -> Result<(), Error> {
    if yes || !is_terminal {
        return Ok(());
    }
    Err(Error::Input(format!(
        "removing axis {axis} takes it out of its server; its runs stay readable (history \
         --run, axis runs), but its learned input is gone. Pass --yes to remove"
    )))
}

/// Takes the axis out of its server; the reply lists its runs, all archived now.
pub async fn remove(link: &Link, axis: &str) -> Result<Runs, Error> {
    ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
    let request = RemoveAxis {
        axis: axis.to_string(),
    };
    connect::request(link, &link.keys().admin(), request.into()).await
}

/// `axis x removed: runs 1 to 3 archived (history --axis x --run N)`.
pub fn removed_line(runs: &Runs) -> String {
    let span = match (runs.runs.first(), runs.runs.last()) {
        (Some(first), Some(last)) if first.run != last.run => {
            format!("runs {} to {}", first.run, last.run)
        }
        (Some(only), _) => format!("run {}", only.run),
        _ => "no runs".to_string(),
    };
    format!(
        "axis {} removed: {span} archived (history --axis {} --run N)",
        runs.axis, runs.axis
    )
}

#[cfg(test)]
mod tests {
    use clap::Parser;
    use ilc_proto::{Boundary, RunSummary};

    use super::*;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: LimitsArgs,
    }

    fn args(flags: &[&str]) -> LimitsArgs {
        let mut argv = vec!["t", "--axis", "x"];
        argv.extend_from_slice(flags);
        Cli::try_parse_from(argv).unwrap().args
    }

    fn current() -> (Limits, Guard) {
        (
            Limits {
                u_min: Some(-3.0),
                u_max: Some(3.0),
                max_slew: Some(0.2),
                ..Limits::default()
            },
            Guard {
                abort_rms: Some(5.0),
                ..Guard::default()
            },
        )
    }

    #[test]
    fn flags_change_only_what_they_name_and_unset_drops_a_setting() {
        let a = args(&[
            "--u-min",
            "-1",
            "--u-max",
            "1",
            "--boundary",
            "from-rest",
            "--gain-drop",
            "10",
            "--unset",
            "abort-rms",
        ]);
        let (l, g) = apply(current(), &a).unwrap();
        assert_eq!(
            l,
            Limits {
                u_min: Some(-1.0),
                u_max: Some(1.0),
                max_slew: Some(0.2),
                boundary: Some(Boundary::FromRest),
                ..Limits::default()
            }
        );
        assert_eq!(
            g,
            Guard {
                gain_drop: Some(10.0),
                ..Guard::default()
            }
        );
        assert!(args(&[]).is_empty() && !a.is_empty());
    }

    #[test]
    fn bad_settings_are_refused_naming_them() {
        for (flags, name) in [
            (&["--gain-drop", "1"][..], "gain_drop"),
            (&["--u-rest", "0.5", "--boundary", "periodic"], "u_rest"),
            (&["--boundary", "from-rest", "--u-rest", "4"], "u_rest = 4"),
            (&["--max-slew", "0.1", "--unset", "max-slew"], "--max-slew"),
        ] {
            let err = apply(current(), &args(flags)).unwrap_err().to_string();
            assert!(err.contains(name), "{flags:?}: {err}");
        }
        let bad = Cli::try_parse_from(["t", "--axis", "x", "--boundary", "loop"]);
        assert!(bad.is_err());
    }

    #[test]
    fn the_change_is_shown_old_to_new() {
        let mut before = crate::status::tests::status("x");
        (before.limits, before.guard) = current();
        let mut after = before.clone();
        after.limits.u_max = Some(1.0);
        after.guard.gain_drop = Some(10.0);
        let text = changed_lines(&before, &after);
        assert!(text.contains("u_max: 3 -> 1"), "{text}");
        assert!(text.contains("gain_drop: none -> 10"), "{text}");
        assert!(!text.contains("u_min"), "{text}");
        assert!(changed_lines(&before, &before).contains("no change"));
    }

    #[test]
    fn remove_wants_yes_at_a_terminal_and_says_where_the_runs_are() {
        assert!(confirm_remove("x", false, true).is_err());
        assert!(confirm_remove("x", true, true).is_ok());
        assert!(confirm_remove("x", false, false).is_ok());
        let run = |run| RunSummary {
            run,
            law: "mfiic".into(),
            trials: 3,
            best_e_rms: None,
            last_e_rms: None,
            archived_unix_ms: Some(1),
        };
        let runs = Runs {
            axis: "x".into(),
            runs: vec![run(1), run(2)],
        };
        assert_eq!(
            removed_line(&runs),
            "axis x removed: runs 1 to 2 archived (history --axis x --run N)"
        );
    }
}

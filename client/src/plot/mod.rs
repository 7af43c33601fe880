//! `ilc-client plot`: SVG plots an engineer can read numbers off.
//!
//! - [`rms`]: E_rms against trial for one or several axes and runs, log y with 1-2-5 tick
//!   labels (at least two in every band), the noise floor A as a dashed line when given,
//!   spikes of the measured error on a broken axis, the noise-free error never broken;
//!   a range of trials (`--trials`), trials on a log scale (`--log-x`).
//! - [`frf`]: the plant's frequency response as the axis's law estimates it, magnitude with
//!   its ±2σ band, phase and confidence over a log frequency axis.
//! - [`signals`]: one trial's u(t) (with the axis's limits and the samples they bind),
//!   e(t) = r − y under its reference, or y(t) over r(t), time in seconds.
//!
//! The log axis (`log_axis`) and the chart drawing (`chart`) are shared with `ilc-repro`'s
//! figures, which include the same files. The tests draw every plot to pixels as well
//! (`png_probe`) and check there the lines and ticks they claim.

mod chart;
pub mod frf;
mod log_axis;
#[cfg(test)]
mod png_probe;
pub mod rms;
pub mod signals;
#[cfg(test)]
mod svg_probe;

use std::path::Path;

use crate::Error;

pub use rms::{check_floor_and_axes, describe_reference, render_svg, AxisTrials, RmsOptions};

/// What `ilc-client plot` draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum What {
    /// E_rms per trial, of one or several axes or runs.
    Rms,
    /// One trial's input u(t), under its reference, with the axis's limits.
    U,
    /// One trial's error e(t) = r(t) − y(t), under its reference.
    E,
    /// One trial's output y(t) over its reference r(t).
    Y,
}

impl std::fmt::Display for What {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(match self {
            What::Rms => "E_rms",
            What::U => "u",
            What::E => "e",
            What::Y => "y",
        })
    }
}

/// Trials `first..=last` (`last` `None`: to the latest), as `--trials A..B` or `A..` gives them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrialRange {
    pub first: u64,
    pub last: Option<u64>,
}

impl TrialRange {
    pub fn contains(&self, trial: u64) -> bool {
        trial >= self.first && self.last.is_none_or(|l| trial <= l)
    }
}

impl std::fmt::Display for TrialRange {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self.last {
            Some(last) => write!(f, "{}–{last}", self.first),
            None => write!(f, "{} on", self.first),
        }
    }
}

impl std::str::FromStr for TrialRange {
    type Err = String;

    /// "A..B" (both included) or "A..", 1 ≤ A ≤ B.
    fn from_str(text: &str) -> Result<TrialRange, String> {
        let bad = || format!("`{text}` is not a range of trials A..B or A.. (1 ≤ A ≤ B)");
        let (a, b) = text.split_once("..").ok_or_else(bad)?;
        let first: u64 = a.trim().parse().map_err(|_| bad())?;
        let last: Option<u64> = match b.trim() {
            "" => None,
            b => Some(b.parse().map_err(|_| bad())?),
        };
        if first == 0 || last.is_some_and(|l| l < first) {
            return Err(bad());
        }
        Ok(TrialRange { first, last })
    }
}

/// The flags of `ilc-client plot` besides the axes and the output file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Request {
    pub trial: Option<u64>,
    /// Runs asked for (empty: the run in progress).
    pub runs: Vec<u64>,
    pub floor: Option<f64>,
    pub trials: Option<TrialRange>,
    pub log_x: bool,
}

/// The flags that go with `what`: u, e and y plot one trial (`--trial`) of one axis in one
/// run, against time; rms plots many trials, of every run asked for.
pub fn check_what(what: What, axes: &[String], request: &Request) -> Result<(), Error> {
    let refuse = |why: String| Err(Error::Input(why));
    let mut runs = request.runs.clone();
    runs.sort_unstable();
    if let Some(w) = runs.windows(2).find(|w| w[0] == w[1]) {
        return refuse(format!("run {} is given twice in --run", w[0]));
    }
    if runs.first() == Some(&0) {
        return refuse("runs are numbered from 1 (see `axis runs`); --run names 0".into());
    }
    match what {
        What::Rms if request.trial.is_some() => {
            refuse("--trial goes with --what u, e or y; an E_rms plot takes --trials A..B".into())
        }
        What::Rms => Ok(()),
        _ if axes.len() != 1 => refuse(format!(
            "--what {what} plots one axis's trial; --axis names {}",
            axes.len()
        )),
        _ if request.trial.is_none() => refuse(format!("--what {what} needs --trial K")),
        _ if request.runs.len() > 1 => refuse(format!(
            "--what {what} plots one trial of one run; --run names {}",
            request.runs.len()
        )),
        _ if request.floor.is_some() => refuse("--floor goes with --what rms".into()),
        _ if request.trials.is_some() => refuse(format!(
            "--trials goes with --what rms; --what {what} plots one trial (--trial K)"
        )),
        _ if request.log_x => refuse("--log-x goes with --what rms".into()),
        _ => Ok(()),
    }
}

/// What the axis's definition adds to a plot of one of its trials.
#[derive(Debug, Clone, Copy, Default)]
pub struct Definition<'a> {
    /// Its law, for the title.
    pub law: Option<&'a str>,
    /// The limits drawn over u.
    pub limits: ilc_proto::Limits,
    /// What r, y and e are measured in, and u.
    pub units: Option<&'a str>,
    pub input_units: Option<&'a str>,
}

impl<'a> From<&'a ilc_proto::AxisConfig> for Definition<'a> {
    fn from(c: &'a ilc_proto::AxisConfig) -> Self {
        Definition {
            law: Some(c.law.name()),
            limits: c.limits,
            units: c.units.as_deref(),
            input_units: c.input_units.as_deref(),
        }
    }
}

/// Trial `s.iteration`'s input (`What::U`, with the axis's limits), error r − y (`What::E`)
/// or output (`What::Y`), with its reference.
pub fn trial_svg(s: &ilc_proto::Signals, what: What, axis: &Definition) -> Result<String, Error> {
    signals::render_svg(&trial_signal(s, what, axis)?)
}

fn trial_signal<'a>(
    s: &'a ilc_proto::Signals,
    what: What,
    axis: &'a Definition<'a>,
) -> Result<signals::TrialSignal<'a>, Error> {
    let shown = match what {
        What::U => signals::Shown::Input(&axis.limits),
        What::E => signals::Shown::Error,
        What::Y => signals::Shown::Output,
        What::Rms => {
            return Err(Error::Input(
                "an E_rms plot is drawn from the history, not one trial".into(),
            ))
        }
    };
    Ok(signals::TrialSignal {
        axis: &s.axis,
        law: axis.law,
        trial: s.iteration,
        run: s.run,
        shown,
        u: &s.u,
        y: &s.y,
        reference: &s.reference,
        sample_period: s.sample_period,
        units: axis.units,
        input_units: axis.input_units,
    })
}

pub fn write_svg(path: &Path, svg: &str) -> Result<(), Error> {
    std::fs::write(path, svg).map_err(|e| Error::file(path, e))
}

fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::Plot(e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signals() -> ilc_proto::Signals {
        ilc_proto::Signals {
            axis: "x".into(),
            run: 1,
            iteration: 7,
            sample_period: 1e-3,
            reference: vec![0.0, 1.0, 0.5, -0.5],
            u: vec![0.1, 2.0, 0.25, -0.75],
            y: vec![0.0, 0.75, 0.5, -0.25],
            drive: None,
        }
    }

    #[test]
    fn the_flags_must_fit_what_is_plotted() {
        let one = ["x".to_string()];
        let two = ["x".to_string(), "y".to_string()];
        let ask = |trial: Option<u64>, runs: &[u64]| Request {
            trial,
            runs: runs.to_vec(),
            ..Request::default()
        };
        let range = Some(TrialRange {
            first: 2,
            last: Some(9),
        });
        let rms = Request {
            floor: Some(0.1),
            trials: range,
            log_x: true,
            ..ask(None, &[1, 3])
        };
        assert!(check_what(What::Rms, &two, &rms).is_ok());
        for what in [What::U, What::E, What::Y] {
            assert!(check_what(what, &one, &ask(Some(3), &[1])).is_ok());
        }
        let err =
            |what, axes: &[String], r: Request| check_what(what, axes, &r).unwrap_err().to_string();
        assert!(err(What::Rms, &one, ask(Some(3), &[])).contains("--trial goes with"));
        assert!(err(What::Rms, &one, ask(None, &[2, 1, 2])).contains("run 2 is given twice"));
        assert!(err(What::Rms, &one, ask(None, &[0])).contains("numbered from 1"));
        assert!(err(What::E, &two, ask(Some(3), &[])).contains("--axis names 2"));
        assert!(err(What::U, &one, ask(None, &[])).contains("needs --trial K"));
        assert!(err(What::Y, &one, ask(Some(3), &[1, 2])).contains("--run names 2"));
        let floor = Request {
            floor: Some(0.1),
            ..ask(Some(1), &[])
        };
        assert!(err(What::E, &one, floor).contains("--floor"));
        let trials = Request {
            trials: range,
            ..ask(Some(1), &[])
        };
        assert!(err(What::U, &one, trials).contains("--trials goes with --what rms"));
        let log_x = Request {
            log_x: true,
            ..ask(Some(1), &[])
        };
        assert!(err(What::Y, &one, log_x).contains("--log-x"));
    }

    #[test]
    fn trial_ranges_parse_and_bad_ones_are_refused() {
        let t: TrialRange = "5..40".parse().unwrap();
        assert_eq!(
            t,
            TrialRange {
                first: 5,
                last: Some(40)
            }
        );
        assert!(t.contains(5) && t.contains(40) && !t.contains(4) && !t.contains(41));
        assert_eq!(t.to_string(), "5–40");
        let open: TrialRange = "7..".parse().unwrap();
        assert!(open.last.is_none() && open.contains(1_000_000) && !open.contains(6));
        for bad in ["0..5", "9..3", "5", "..5", "a..b", "5..x", ""] {
            let err = bad.parse::<TrialRange>().unwrap_err();
            assert!(err.contains("not a range of trials"), "{bad}: {err}");
        }
    }

    /// The error panel shows r − y, sample by sample: its caption's RMS and peak are those of
    /// e = (0, 0.25, 0, −0.25), and the input panel's those of u.
    #[test]
    fn e_is_r_minus_y_and_u_is_the_input() {
        let none = Definition::default();
        let mfiic = Definition {
            law: Some("mfiic"),
            ..Definition::default()
        };
        let e = trial_svg(&signals(), What::E, &mfiic).unwrap();
        assert!(
            e.contains("axis x, law mfiic, run 1, trial 7: error e(t) = r(t) − y(t)"),
            "{e}"
        );
        assert!(e.contains("e(t): RMS 0.1768, max |e| 0.25"), "{e}");
        let u = trial_svg(&signals(), What::U, &none).unwrap();
        assert!(u.contains("axis x, run 1, trial 7: input u(t)"), "{u}");
        assert!(u.contains("max |u| 2"), "{u}");
        let y = trial_svg(&signals(), What::Y, &none).unwrap();
        assert!(
            y.contains("trial 7: output y(t) over reference r(t)"),
            "{y}"
        );
        // y = (0, 0.75, 0.5, −0.25): RMS √(0.875/4) = 0.4677; e as above.
        assert!(
            y.contains("y(t): RMS 0.4677; e = r − y: RMS 0.1768, max |e| 0.25"),
            "{y}"
        );
        assert!(trial_svg(&signals(), What::Rms, &none).is_err());
        assert!(
            e.contains("e [output units]") && u.contains("u [drive units]"),
            "{e}"
        );
    }

    /// An axis with units shows them on every signal's axis label.
    #[test]
    fn the_axis_labels_carry_the_axis_units() {
        let mm = Definition {
            units: Some("mm"),
            input_units: Some("V"),
            ..Definition::default()
        };
        let e = trial_svg(&signals(), What::E, &mm).unwrap();
        assert!(e.contains("e [mm]") && e.contains("r [mm]"), "{e}");
        let u = trial_svg(&signals(), What::U, &mm).unwrap();
        assert!(u.contains("u [V]") && u.contains("r [mm]"), "{u}");
        let y = trial_svg(&signals(), What::Y, &mm).unwrap();
        assert!(
            y.contains("r, y [mm]") && !y.contains("output units"),
            "{y}"
        );
    }
}

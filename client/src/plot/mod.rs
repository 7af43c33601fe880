//! `ilc-client plot`: SVG plots an engineer can read numbers off.
//!
//! - [`rms`]: E_rms against trial for one or several axes, log y with 1-2-5 tick labels,
//!   the noise floor A as a dashed line when given, spikes on a broken axis.
//! - [`signals`]: one trial's u(t) or e(t) = r − y under its reference r(t), time in seconds.
//!
//! The log axis (`log_axis`) and the chart drawing (`chart`) are shared with `ilc-repro`'s
//! figures, which include the same files.

mod chart;
mod log_axis;
pub mod rms;
pub mod signals;
#[cfg(test)]
mod svg_probe;

use std::path::Path;

use crate::Error;

pub use rms::{check_request, describe_reference, render_svg, AxisTrials};

/// What `ilc-client plot` draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum What {
    /// E_rms per trial, of one or several axes.
    Rms,
    /// One trial's input u(t), under its reference.
    U,
    /// One trial's error e(t) = r(t) − y(t), under its reference.
    E,
}

impl std::fmt::Display for What {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(match self {
            What::Rms => "E_rms",
            What::U => "u",
            What::E => "e",
        })
    }
}

/// The flags that go with `what`: u and e plot one trial (`--trial`) of one axis and have
/// no noise floor; rms plots every trial, so `--trial` and `--run` have no meaning there.
pub fn check_what(
    what: What,
    axes: &[String],
    trial: Option<u64>,
    run: Option<u64>,
    floor: Option<f64>,
) -> Result<(), Error> {
    let refuse = |why: String| Err(Error::Input(why));
    match what {
        What::Rms if trial.is_some() || run.is_some() => {
            refuse("--trial and --run go with --what u or --what e, not rms".into())
        }
        What::Rms => Ok(()),
        _ if axes.len() != 1 => refuse(format!(
            "--what {what} plots one axis's trial; --axis names {}",
            axes.len()
        )),
        _ if trial.is_none() => refuse(format!("--what {what} needs --trial K")),
        _ if floor.is_some() => refuse("--floor goes with --what rms".into()),
        _ => Ok(()),
    }
}

/// Trial `s.iteration`'s input (`What::U`) or error r − y (`What::E`) under its reference.
pub fn trial_svg(s: &ilc_proto::Signals, what: What, law: Option<&str>) -> Result<String, Error> {
    let (shown, values): (_, Vec<f64>) = match what {
        What::U => (signals::Shown::Input, s.u.clone()),
        What::E => (
            signals::Shown::Error,
            s.reference.iter().zip(&s.y).map(|(r, y)| r - y).collect(),
        ),
        What::Rms => {
            return Err(Error::Input(
                "an E_rms plot is drawn from the history, not one trial".into(),
            ))
        }
    };
    signals::render_svg(&signals::TrialSignal {
        axis: &s.axis,
        law,
        trial: s.iteration,
        shown,
        values: &values,
        reference: &s.reference,
        sample_period: s.sample_period,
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
        assert!(check_what(What::Rms, &two, None, None, Some(0.1)).is_ok());
        assert!(check_what(What::U, &one, Some(3), Some(1), None).is_ok());
        let err = |r: Result<(), Error>| r.unwrap_err().to_string();
        assert!(err(check_what(What::Rms, &one, Some(3), None, None)).contains("--trial and --run"));
        assert!(err(check_what(What::E, &two, Some(3), None, None)).contains("--axis names 2"));
        assert!(err(check_what(What::U, &one, None, None, None)).contains("needs --trial K"));
        assert!(err(check_what(What::E, &one, Some(1), None, Some(0.1))).contains("--floor"));
    }

    /// The error panel shows r − y, sample by sample: its caption's RMS and peak are those of
    /// e = (0, 0.25, 0, −0.25), and the input panel's those of u.
    #[test]
    fn e_is_r_minus_y_and_u_is_the_input() {
        let e = trial_svg(&signals(), What::E, Some("mfiic")).unwrap();
        assert!(
            e.contains("axis x, law mfiic, trial 7: error e(t) = r(t) − y(t)"),
            "{e}"
        );
        assert!(e.contains("e(t): RMS 0.1768, max |e| 0.25"), "{e}");
        let u = trial_svg(&signals(), What::U, None).unwrap();
        assert!(u.contains("axis x, trial 7: input u(t)"), "{u}");
        assert!(u.contains("max |u| 2"), "{u}");
        assert!(trial_svg(&signals(), What::Rms, None).is_err());
    }
}

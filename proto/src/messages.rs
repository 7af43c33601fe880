//! Every payload exchanged with the server, wrapped in one self-describing [`Message`].
//!
//! Field order is wire order (see README.md): append new fields at the end of a struct and new
//! variants at the end of an enum, and bump the protocol version when doing either.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::drive::DriveReport;
use crate::error::ProtoError;
use crate::limits::{bounded, MAX_HISTORY_RECORDS, MAX_RUNS};
use crate::safety::{
    AxisEvent, Binding, ClampSummary, ClampTotals, Guard, Hold, Limits, TrialOutcome,
};
use crate::spec::{DetectorConfig, LawSpec, ReferenceSpec, StageBounds};
#[cfg(doc)]
use crate::tasks::TaskSummary;
use crate::tasks::{AddTask, RemoveTask, TaskList, TaskStart};

/// Measured output of one trial, sent by a plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialReport {
    pub axis: String,
    /// 1-based; trial `iteration` was driven with the input the server sent for `iteration`.
    pub iteration: u64,
    /// Measured output y_i, one sample per reference sample.
    pub y: Vec<f64>,
    /// Noise-free output, sent only by simulators so the server can record the clean error.
    pub y_clean: Option<Vec<f64>>,
    /// What the drive said about the trial, if it said anything.
    pub drive: Option<DriveReport>,
    /// The task the trial ran ([`crate::tasks`]); `None`: the one the axis is on, as a plant
    /// of protocol 7 or earlier says. A report for another task than the axis's current one
    /// is refused: its input was not the one sent.
    pub task: Option<String>,
}

/// Sent by a plant that (re)starts and needs the current input.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputRequest {
    pub axis: String,
    /// The task the plant runs next; `None`: the one the axis is on. Another one switches
    /// the axis to it (stored before the reply): the reply is that task's input.
    pub task: Option<String>,
}

/// How a per-bin update changed the input.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct GainSummary {
    /// Iteration-axis gain ρ_i.
    pub iteration_gain: f64,
    /// Smallest, mean and largest per-bin gain over the updated bins.
    pub min: f64,
    pub mean: f64,
    pub max: f64,
    /// DFT bins that were updated (the rest were below the threshold).
    pub bins_updated: u32,
}

/// The input to drive trial `iteration` with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NextInput {
    pub axis: String,
    pub iteration: u64,
    pub u: Vec<f64>,
    /// How the update that made `u` changed it; `None` for iteration 1 and for laws that do
    /// not work per DFT bin.
    pub gain: Option<GainSummary>,
    /// Measured RMS error of trial `iteration − 1`; `None` for iteration 1.
    pub e_rms: Option<f64>,
    /// How the projection onto the axis limits changed the law's proposal; `None` if it did
    /// not.
    pub clamp: Option<ClampSummary>,
    /// Set while the axis is held: `u` is the held input, and learning is paused.
    pub held: Option<Hold>,
}

/// Why a request failed. The wire carries the variant index, JSON the [`as_str`](Self::as_str) name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ErrorCode {
    BadVersion,
    Malformed,
    Oversize,
    UnknownAxis,
    /// A sample array does not have the axis's length N.
    WrongLength,
    /// NaN or infinity in a sample array.
    NonFinite,
    /// A trial report for an iteration whose input was not sent yet.
    FutureIteration,
    AxisExists,
    AxisStopped,
    InvalidConfig,
    Storage,
    Internal,
    /// A valid message that does not belong on this key.
    UnexpectedMessage,
    /// A history run that the axis does not have.
    UnknownRun,
    /// A hold or resume that does not fit the axis's state.
    HoldState,
    /// The server holds its `max_axes` axes already.
    TooManyAxes,
    /// A report for an iteration already recorded, whose y differs from the recorded one:
    /// not a resend, so another plant is driving the axis. The recorded trial stands.
    Conflict,
    /// A [`SignalsRequest`] for a trial whose signals the server does not hold: not recorded,
    /// recorded without them, or the server does not keep signals (`keep_signals = false`).
    NoSignals,
    /// A reset of an axis that has [`MAX_RUNS`] runs already.
    TooManyRuns,
    /// A [`RemoveAxis`] of an axis whose plant is online (its liveliness token is present).
    AxisInUse,
    /// The axis's stored state is damaged (the message names the record): its server keeps
    /// it, answers nothing but this, and sends no input.
    OutOfService,
    /// A [`FrfRequest`] of an axis whose law keeps no model of the plant, or has not learned
    /// a trial yet.
    NoModel,
    /// The axis's queue is full: the request was not taken, and nothing changed. Send it
    /// again after a pause (a plant backs off as after `storage`).
    Busy,
    /// A task the axis does not have ([`crate::tasks`]).
    UnknownTask,
}

impl ErrorCode {
    /// Stable kebab-case name, for logs and scripts.
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorCode::BadVersion => "bad-version",
            ErrorCode::Malformed => "malformed",
            ErrorCode::Oversize => "oversize",
            ErrorCode::UnknownAxis => "unknown-axis",
            ErrorCode::WrongLength => "wrong-length",
            ErrorCode::NonFinite => "non-finite",
            ErrorCode::FutureIteration => "future-iteration",
            ErrorCode::AxisExists => "axis-exists",
            ErrorCode::AxisStopped => "axis-stopped",
            ErrorCode::InvalidConfig => "invalid-config",
            ErrorCode::Storage => "storage",
            ErrorCode::Internal => "internal",
            ErrorCode::UnexpectedMessage => "unexpected-message",
            ErrorCode::UnknownRun => "unknown-run",
            ErrorCode::HoldState => "hold-state",
            ErrorCode::TooManyAxes => "too-many-axes",
            ErrorCode::Conflict => "conflict",
            ErrorCode::NoSignals => "no-signals",
            ErrorCode::TooManyRuns => "too-many-runs",
            ErrorCode::AxisInUse => "axis-in-use",
            ErrorCode::OutOfService => "out-of-service",
            ErrorCode::NoModel => "no-model",
            ErrorCode::Busy => "busy",
            ErrorCode::UnknownTask => "unknown-task",
        }
    }
}

impl fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A failed request: the reply in place of the expected one.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ErrorReply {
    pub code: ErrorCode,
    pub message: String,
}

impl fmt::Display for ErrorReply {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.code, self.message)
    }
}

/// When an axis stops learning. The default never stops.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StopRule {
    /// Stop after this many trials.
    pub max_trials: Option<u64>,
    /// Stop once a trial's measured RMS error is at or below this.
    pub target_rms: Option<f64>,
}

/// Everything needed to create an axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisConfig {
    pub id: String,
    pub law: LawSpec,
    pub reference: ReferenceSpec,
    pub stages: StageBounds,
    pub stop: StopRule,
    pub limits: Limits,
    pub guard: Guard,
    /// Detect plant changes and restart the law on each; `None`: never.
    pub detector: Option<DetectorConfig>,
    /// What r, y and e are measured in ("mm", "µm"), shown beside them; free text, checked
    /// by [`check_units`].
    pub units: Option<String>,
    /// What u is measured in ("V", "A").
    pub input_units: Option<String>,
}

/// The longest `units` or `input_units`, in bytes.
pub const MAX_UNITS_BYTES: usize = 16;

/// A unit label is 1–[`MAX_UNITS_BYTES`] bytes of printable text, without spaces at either
/// end, so that it can sit beside a number in a status line or an axis label.
pub fn check_units(what: &str, units: &str) -> Result<(), String> {
    if units.is_empty() || units.len() > MAX_UNITS_BYTES {
        return Err(format!(
            "{what} must be 1 to {MAX_UNITS_BYTES} bytes, got {} ({units:?})",
            units.len()
        ));
    }
    if units.chars().any(char::is_control) || units.trim() != units {
        return Err(format!(
            "{what} must be printable text without leading or trailing spaces, got {units:?}"
        ));
    }
    Ok(())
}

/// Mean RMS error over each stage's trials; `None` until the stage has a trial.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StageMeans {
    pub e1: Option<f64>,
    pub e2: Option<f64>,
    pub e3: Option<f64>,
}

/// Snapshot of one axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisStatus {
    pub id: String,
    /// The law's name ([`LawSpec::name`]).
    pub law: String,
    /// Samples per trial.
    pub n: u32,
    /// Number of the last accepted trial (0 before the first); the current input is for
    /// `iteration + 1`.
    pub iteration: u64,
    /// Trials accepted since the axis was created or last reset (equals `iteration`).
    pub trials_done: u64,
    pub last_e_rms: Option<f64>,
    pub best_e_rms: Option<f64>,
    pub last_e_rms_noise_free: Option<f64>,
    pub stages: StageMeans,
    /// A plant liveliness token for the axis is present.
    pub plant_online: bool,
    pub last_seen_unix_ms: Option<u64>,
    /// Why the axis stopped learning, if it has.
    pub stopped: Option<String>,
    /// Set while the axis is held.
    pub held: Option<Hold>,
    /// How often the projection onto the limits changed an input in this run.
    pub clamps: ClampTotals,
    /// The run the axis is in: 1 until the first reset, then one more per reset.
    pub run: u64,
    pub limits: Limits,
    pub guard: Guard,
    /// Reports refused as [`ErrorCode::Conflict`] in this run.
    pub conflicts: u64,
    /// The name of the server that answered (its `<ns>/alive/server/<name>` token).
    pub server: String,
    /// Set once the projection has changed every input for [`LIMITED_AFTER`] trials in a row:
    /// the limits the current input sits on. The law then cannot reach its floor.
    pub limited: Option<Binding>,
    /// [`AxisConfig::units`] and [`AxisConfig::input_units`].
    pub units: Option<String>,
    pub input_units: Option<String>,
    /// The answering server's state store file, and the space left on its disk, in bytes, as
    /// last measured (once a minute); `None` where it could not be measured.
    pub store_bytes: Option<u64>,
    pub disk_free_bytes: Option<u64>,
    /// The task the axis is on (the current input is its), and every task of the axis.
    pub task: String,
    pub tasks: TaskList,
}

/// Trials in a row whose every input the limits changed before an axis shows as limited.
pub const LIMITED_AFTER: u64 = 10;

/// One row of per-trial history.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    pub iteration: u64,
    pub e_rms: f64,
    pub e_rms_noise_free: Option<f64>,
    /// Gain of the update made from this trial; `None` for laws that do not work per DFT bin.
    pub gain: Option<GainSummary>,
    pub unix_ms: u64,
    /// How the projection onto the limits changed the next input; `None` if it did not.
    pub clamp: Option<ClampSummary>,
    pub outcome: TrialOutcome,
    /// The drive's status word, when the report carried a [`DriveReport`].
    pub drive_status: Option<u32>,
    /// [`y_hash`] of the trial's y, so that a resend can be told from a different report of
    /// the same iteration; `None` for trials recorded before protocol 4.
    pub y_hash: Option<u64>,
    /// The id of the trial's task ([`TaskSummary::id`]; 0 for trials recorded before
    /// protocol 8, when every axis had one task).
    pub task: u32,
    /// Set on the first trial after a switch to the task: how its input was made.
    pub task_start: Option<TaskStart>,
}

/// [`TrialRecord::y_hash`] of a measured output: FNV-1a (64-bit) over the little-endian
/// bytes of every sample in order. Not a cryptographic hash: it tells a resend from a
/// second plant's report, not a forgery from a resend.
pub fn y_hash(y: &[f64]) -> u64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    y.iter()
        .flat_map(|v| v.to_le_bytes())
        .fold(OFFSET, |h, b| (h ^ u64::from(b)).wrapping_mul(PRIME))
}

/// Published after every trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    pub axis: String,
    pub record: TrialRecord,
}

/// Ask for one axis's status, or every axis's when `axis` is `None`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StatusRequest {
    pub axis: Option<String>,
}

/// Ask for records of iterations `from..=to` (`to = None`: to the latest), at most
/// [`MAX_HISTORY_RECORDS`](crate::limits::MAX_HISTORY_RECORDS) per reply.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct HistoryRequest {
    pub axis: String,
    pub from: u64,
    pub to: Option<u64>,
    /// An archived run ([`Runs`]); `None` for the run in progress.
    pub run: Option<u64>,
}

/// Reply to a [`HistoryRequest`], in iteration order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct History {
    pub axis: String,
    /// At most [`MAX_HISTORY_RECORDS`](crate::limits::MAX_HISTORY_RECORDS).
    #[serde(deserialize_with = "bounded::deserialize::<_, _, MAX_HISTORY_RECORDS>")]
    pub records: Vec<TrialRecord>,
}

/// Ask for the learned (current) input of an axis; the reply is a [`NextInput`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ExportRequest {
    pub axis: String,
    /// The task whose learned input to send; `None`: the one the axis is on.
    pub task: Option<String>,
}

/// Start an axis again from iteration 1, keeping its trials so far as an archived run; the
/// reply is an [`AxisStatus`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResetAxis {
    pub axis: String,
}

/// Stop learning and keep answering with the current input; the reply is an [`AxisStatus`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct HoldAxis {
    pub axis: String,
}

/// Learn again from the next trial of a held axis; the reply is an [`AxisStatus`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResumeAxis {
    pub axis: String,
}

/// Ask for an axis's runs; the reply is [`Runs`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunsRequest {
    pub axis: String,
}

/// One run of an axis: its trials from iteration 1 up to a reset (or to now).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub run: u64,
    pub law: String,
    pub trials: u64,
    pub best_e_rms: Option<f64>,
    pub last_e_rms: Option<f64>,
    /// When the reset that archived it happened; `None` for the run in progress.
    pub archived_unix_ms: Option<u64>,
}

/// Reply to [`RunsRequest`]: archived runs in order, then the run in progress.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Runs {
    pub axis: String,
    /// At most [`MAX_RUNS`](crate::limits::MAX_RUNS).
    #[serde(deserialize_with = "bounded::deserialize::<_, _, MAX_RUNS>")]
    pub runs: Vec<RunSummary>,
}

/// Published on the progress keys when an axis holds, resumes or is reset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventNotice {
    pub axis: String,
    pub event: AxisEvent,
}

/// Ask for the signals of one recorded trial; the reply is [`Signals`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SignalsRequest {
    pub axis: String,
    /// An archived run ([`Runs`]); `None` for the run in progress.
    pub run: Option<u64>,
    pub iteration: u64,
}

/// One recorded trial: the input it was driven with and what was measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Signals {
    pub axis: String,
    pub run: u64,
    pub iteration: u64,
    /// Seconds between samples.
    pub sample_period: f64,
    /// The reference r the axis tracks; e = r − y.
    pub reference: Vec<f64>,
    /// The input the trial was driven with.
    pub u: Vec<f64>,
    /// The measured output.
    pub y: Vec<f64>,
    pub drive: Option<DriveReport>,
}

/// Ask for the configuration an axis was created with; the reply is [`AxisDefinition`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConfigRequest {
    pub axis: String,
    /// The task whose reference the definition is to hold; `None`: the axis's first task's
    /// (the one it was created with).
    pub task: Option<String>,
}

/// Reply to [`ConfigRequest`]: what the axis tracks (its reference, sample period, or the asked
/// task's reference) and its law, as created, with its limits and guard as they are now (a
/// [`SetLimits`] or the server's file may have changed them since).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisDefinition {
    pub config: AxisConfig,
}

/// Replace an axis's limits and guard, live and stored; the reply is an [`AxisStatus`]. The
/// current input is projected onto the new limits at once: the next input sent meets them,
/// even where that takes a larger step than the old trust region allowed (the new limits win).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetLimits {
    pub axis: String,
    pub limits: Limits,
    pub guard: Guard,
}

/// Take an axis out of the server and its store, archiving the run in progress: every run's
/// trials stay readable by [`HistoryRequest`] with `run` set, and [`RunsRequest`] lists them.
/// Refused with [`ErrorCode::AxisInUse`] while the axis's plant is online. The reply is
/// [`Runs`]: the axis's runs, all archived now.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RemoveAxis {
    pub axis: String,
}

/// Give an axis to server `to` (admin key; every server acts on it): each other server
/// leaves the axis to `to` from then on, across its restarts, and the one serving it stops;
/// `to` takes it, from its store or its file. The reply, from `to`, is an [`AxisStatus`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct HandoverAxis {
    pub axis: String,
    pub to: String,
}

/// Create an axis whose first trial is driven with `initial_input` instead of u₁ = r: a
/// feedforward, or an input exported from another axis. The server projects it onto the
/// axis's limits like every input it sends (the clamp is reported); it must have N finite
/// samples. The reply is an [`AxisStatus`]. A reset starts the next run from u₁ = r again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CreateAxisWithInput {
    pub config: AxisConfig,
    pub initial_input: Vec<f64>,
}

/// Ask for the plant's frequency response as an axis's law estimates it; the reply is
/// [`FrequencyResponse`], or `no-model` for a law that keeps no model (the inversion laws) or
/// one that has not learned a trial yet.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrfRequest {
    pub axis: String,
}

/// Ĝ(k) on the trial's DFT grid, f_k = k/(N·T) for k = 0…N/2, with its variance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrequencyResponse {
    pub axis: String,
    /// The law whose estimate this is.
    pub law: String,
    /// Samples per trial and the sample period T in seconds.
    pub n: u32,
    pub sample_period: f64,
    /// Trials the estimate rests on since the law started or last restarted, each counted by
    /// what forgetting leaves of it (Σλ^{i−j}; the plain count when nothing is forgotten).
    pub trials: f64,
    /// One per bin k = 0…N/2, in order.
    pub bins: Vec<FrfBin>,
}

/// One bin of a [`FrequencyResponse`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrfBin {
    /// Ĝ(k) = re + j·im; `None` where no trial has excited the bin.
    pub response: Option<(f64, f64)>,
    /// E|Ĝ(k) − G(k)|² as the residuals measure it; 0 while they cannot (one trial).
    pub variance: f64,
}

impl FrfBin {
    /// c = |Ĝ|²/(|Ĝ|² + Var Ĝ) ∈ [0, 1]: how far a step by 1/Ĝ can be trusted (1 for an exact
    /// estimate, 0 where nothing is known).
    pub fn confidence(&self) -> f64 {
        match self.response {
            Some((re, im)) => {
                let g2 = re * re + im * im;
                if g2 + self.variance > 0.0 {
                    g2 / (g2 + self.variance)
                } else {
                    0.0
                }
            }
            None => 0.0,
        }
    }
}

/// Declares [`Message`] with one variant per payload, plus the conversions to and from it.
macro_rules! messages {
    ($($(#[$doc:meta])* $variant:ident($ty:ty),)*) => {
        /// Every payload on the wire. The variant index (declaration order) is the wire tag.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub enum Message {
            $($(#[$doc])* $variant($ty),)*
        }

        impl Message {
            /// Variant name, for errors and logs.
            pub fn name(&self) -> &'static str {
                match self {
                    $(Message::$variant(_) => stringify!($variant),)*
                }
            }
        }

        $(
            impl From<$ty> for Message {
                fn from(payload: $ty) -> Self {
                    Message::$variant(payload)
                }
            }

            impl TryFrom<Message> for $ty {
                type Error = ProtoError;

                fn try_from(msg: Message) -> Result<Self, ProtoError> {
                    match msg {
                        Message::$variant(payload) => Ok(payload),
                        other => Err(other.mismatch(stringify!($variant))),
                    }
                }
            }
        )*
    };
}

messages! {
    /// Plant → server on the trial key.
    TrialReport(TrialReport),
    /// Plant → server on the trial key.
    InputRequest(InputRequest),
    /// Server → plant, reply on the trial key; also the reply to [`ExportRequest`].
    NextInput(NextInput),
    /// Server → anyone, in place of the expected reply.
    ErrorReply(ErrorReply),
    /// Client → server on the status keys.
    StatusRequest(StatusRequest),
    /// Server → client, reply to [`StatusRequest`], [`CreateAxis`](Message::CreateAxis)
    /// and [`ResetAxis`].
    AxisStatus(AxisStatus),
    /// Client → server on the history key.
    HistoryRequest(HistoryRequest),
    /// Server → client, reply to [`HistoryRequest`].
    History(History),
    /// Client → server on the export key.
    ExportRequest(ExportRequest),
    /// Client → server on the admin key.
    CreateAxis(AxisConfig),
    /// Client → server on the admin key.
    ResetAxis(ResetAxis),
    /// Server publication on the progress keys.
    Progress(Progress),
    /// Client → server on the admin key.
    HoldAxis(HoldAxis),
    /// Client → server on the admin key.
    ResumeAxis(ResumeAxis),
    /// Client → server on the history key.
    RunsRequest(RunsRequest),
    /// Server → client, reply to [`RunsRequest`].
    Runs(Runs),
    /// Server publication on the progress keys.
    EventNotice(EventNotice),
    /// Client → server on the history key.
    SignalsRequest(SignalsRequest),
    /// Server → client, reply to [`SignalsRequest`].
    Signals(Signals),
    /// Plant or client → server on the status key.
    ConfigRequest(ConfigRequest),
    /// Server → plant or client, reply to [`ConfigRequest`].
    AxisDefinition(AxisDefinition),
    /// Client → server on the admin key; the reply is an [`AxisStatus`].
    SetLimits(SetLimits),
    /// Client → server on the admin key; the reply is [`Runs`].
    RemoveAxis(RemoveAxis),
    /// Client → server on the admin key.
    HandoverAxis(HandoverAxis),
    /// Client → server on the admin key; the reply is an [`AxisStatus`].
    CreateAxisWithInput(CreateAxisWithInput),
    /// Client → server on the status key.
    FrfRequest(FrfRequest),
    /// Server → client, reply to [`FrfRequest`].
    FrequencyResponse(FrequencyResponse),
    /// Client → server on the admin key; the reply is an [`AxisStatus`].
    AddTask(AddTask),
    /// Client → server on the admin key; the reply is an [`AxisStatus`].
    RemoveTask(RemoveTask),
}

impl Message {
    /// The error for wanting `expected` and getting `self`; an [`ErrorReply`] becomes
    /// [`ProtoError::Remote`] so the peer's reason is not lost.
    fn mismatch(self, expected: &'static str) -> ProtoError {
        match self {
            Message::ErrorReply(reply) => ProtoError::Remote(reply),
            other => ProtoError::Unexpected {
                expected,
                got: other.name(),
            },
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    #[test]
    fn error_code_names_are_kebab_case_and_match_serde() {
        for code in all_error_codes() {
            let json = serde_json::to_string(&code).unwrap();
            assert_eq!(json, format!("\"{}\"", code.as_str()));
            assert_eq!(code.to_string(), code.as_str());
            assert!(code
                .as_str()
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b == b'-'));
        }
    }

    /// FNV-1a's published offset basis for no input, and its value for the eight bytes of
    /// 1.0 (`00 .. 00 f0 3f`), worked out by hand from the definition.
    #[test]
    fn y_hash_is_fnv1a_of_the_le_bytes() {
        assert_eq!(y_hash(&[]), 0xcbf2_9ce4_8422_2325);
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in [0u8, 0, 0, 0, 0, 0, 0xf0, 0x3f] {
            h = (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
        }
        assert_eq!(y_hash(&[1.0]), h);
        assert_ne!(y_hash(&[1.0, 2.0]), y_hash(&[2.0, 1.0]));
        assert_ne!(y_hash(&[0.0]), y_hash(&[-0.0]));
    }

    #[test]
    fn conversions_name_both_sides() {
        let msg = Message::from(StatusRequest { axis: None });
        assert_eq!(msg.name(), "StatusRequest");
        let err = TrialReport::try_from(msg).unwrap_err();
        assert_eq!(
            err.to_string(),
            "expected a TrialReport, got a StatusRequest"
        );
    }

    #[test]
    fn error_reply_converts_to_remote_error() {
        let reply = ErrorReply {
            code: ErrorCode::WrongLength,
            message: "y has 3 samples, axis has 4".into(),
        };
        let err = NextInput::try_from(Message::from(reply.clone())).unwrap_err();
        assert_eq!(err, ProtoError::Remote(reply.clone()));
        assert_eq!(
            ErrorReply::try_from(Message::ErrorReply(reply.clone())),
            Ok(reply)
        );
    }

    #[test]
    fn create_axis_wraps_axis_config() {
        let cfg = AxisConfig {
            id: "x".into(),
            law: LawSpec::Inversion(crate::spec::InversionSpec {
                name: "mfiic".into(),
                gain: crate::spec::GainSpec {
                    schedule: crate::spec::Schedule::Constant { c: 1.0 },
                    floor: 0.0,
                    raised_cosine_eps: None,
                    threshold_rel: 1e-9,
                },
            }),
            reference: ReferenceSpec::paper_chirp(100.0),
            stages: StageBounds::default(),
            stop: StopRule::default(),
            limits: Limits::default(),
            guard: Guard::default(),
            detector: None,
            units: None,
            input_units: None,
        };
        let msg = Message::from(cfg.clone());
        assert_eq!(msg.name(), "CreateAxis");
        assert_eq!(AxisConfig::try_from(msg), Ok(cfg));
    }

    /// Every code in declaration (wire index) order.
    pub(crate) fn all_error_codes() -> Vec<ErrorCode> {
        use ErrorCode::*;
        vec![
            BadVersion,
            Malformed,
            Oversize,
            UnknownAxis,
            WrongLength,
            NonFinite,
            FutureIteration,
            AxisExists,
            AxisStopped,
            InvalidConfig,
            Storage,
            Internal,
            UnexpectedMessage,
            UnknownRun,
            HoldState,
            TooManyAxes,
            Conflict,
            NoSignals,
            TooManyRuns,
            AxisInUse,
            OutOfService,
            NoModel,
            Busy,
            UnknownTask,
        ]
    }
}

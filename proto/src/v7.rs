//! Protocol 7, frozen: what a peer of the previous release sends and reads, so that a server of
//! this release answers it in its own version (README.md, "Upgrading a line"). Only the types
//! whose layout changed in protocol 8 are copied here, as they were; every other message is
//! shared with the current protocol, byte for byte. Nothing here may change: a change is a new
//! protocol, and then protocol 8 is frozen beside this one and this module goes.
//!
//! What protocol 8 changed: tasks ([`crate::tasks`]). [`TrialReport`] and [`InputRequest`]
//! gained `task`, as did [`ExportRequest`] and [`ConfigRequest`], [`TrialRecord`] `task` and `task_start` (so [`Progress`] and [`History`]
//! changed with it), [`AxisStatus`] `task` and `tasks`; the messages `AddTask` and
//! `RemoveTask` and the error code `unknown-task` are new.

use serde::{Deserialize, Serialize};

use crate::drive::DriveReport;
use crate::error::ProtoError;
use crate::limits::{bounded, MAX_HISTORY_RECORDS};
use crate::messages::{self as current, *};
use crate::safety::{Binding, ClampSummary, ClampTotals, Guard, Hold, Limits, TrialOutcome};
use crate::tasks::DEFAULT_TASK;

/// The version these types are.
pub const VERSION: u16 = 7;

/// [`current::TrialReport`] without a task: the trial ran the axis's current one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialReport {
    pub axis: String,
    pub iteration: u64,
    pub y: Vec<f64>,
    pub y_clean: Option<Vec<f64>>,
    pub drive: Option<DriveReport>,
}

/// [`current::InputRequest`] without a task.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputRequest {
    pub axis: String,
}

/// [`current::ExportRequest`] without a task.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ExportRequest {
    pub axis: String,
}

/// [`current::ConfigRequest`] without a task.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConfigRequest {
    pub axis: String,
}

/// [`current::TrialRecord`] without its task.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    pub iteration: u64,
    pub e_rms: f64,
    pub e_rms_noise_free: Option<f64>,
    pub gain: Option<GainSummary>,
    pub unix_ms: u64,
    pub clamp: Option<ClampSummary>,
    pub outcome: TrialOutcome,
    pub drive_status: Option<u32>,
    pub y_hash: Option<u64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    pub axis: String,
    pub record: TrialRecord,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct History {
    pub axis: String,
    #[serde(deserialize_with = "bounded::deserialize::<_, _, MAX_HISTORY_RECORDS>")]
    pub records: Vec<TrialRecord>,
}

/// [`current::AxisStatus`] without tasks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisStatus {
    pub id: String,
    pub law: String,
    pub n: u32,
    pub iteration: u64,
    pub trials_done: u64,
    pub last_e_rms: Option<f64>,
    pub best_e_rms: Option<f64>,
    pub last_e_rms_noise_free: Option<f64>,
    pub stages: StageMeans,
    pub plant_online: bool,
    pub last_seen_unix_ms: Option<u64>,
    pub stopped: Option<String>,
    pub held: Option<Hold>,
    pub clamps: ClampTotals,
    pub run: u64,
    pub limits: Limits,
    pub guard: Guard,
    pub conflicts: u64,
    pub server: String,
    pub limited: Option<Binding>,
    pub units: Option<String>,
    pub input_units: Option<String>,
    pub store_bytes: Option<u64>,
    pub disk_free_bytes: Option<u64>,
}

/// Protocol 7's messages, in its wire order (the variant index is the tag).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Message {
    TrialReport(TrialReport),
    InputRequest(InputRequest),
    NextInput(NextInput),
    ErrorReply(ErrorReply),
    StatusRequest(StatusRequest),
    AxisStatus(AxisStatus),
    HistoryRequest(HistoryRequest),
    History(History),
    ExportRequest(ExportRequest),
    CreateAxis(AxisConfig),
    ResetAxis(ResetAxis),
    Progress(Progress),
    HoldAxis(HoldAxis),
    ResumeAxis(ResumeAxis),
    RunsRequest(RunsRequest),
    Runs(Runs),
    EventNotice(EventNotice),
    SignalsRequest(SignalsRequest),
    Signals(Signals),
    ConfigRequest(ConfigRequest),
    AxisDefinition(AxisDefinition),
    SetLimits(SetLimits),
    RemoveAxis(RemoveAxis),
    HandoverAxis(HandoverAxis),
    CreateAxisWithInput(CreateAxisWithInput),
    FrfRequest(FrfRequest),
    FrequencyResponse(FrequencyResponse),
}

impl From<TrialRecord> for current::TrialRecord {
    /// A trial recorded before tasks ran the axis's first task, id 0.
    fn from(r: TrialRecord) -> Self {
        current::TrialRecord {
            iteration: r.iteration,
            e_rms: r.e_rms,
            e_rms_noise_free: r.e_rms_noise_free,
            gain: r.gain,
            unix_ms: r.unix_ms,
            clamp: r.clamp,
            outcome: r.outcome,
            drive_status: r.drive_status,
            y_hash: r.y_hash,
            task: 0,
            task_start: None,
        }
    }
}

impl From<current::TrialRecord> for TrialRecord {
    fn from(r: current::TrialRecord) -> Self {
        TrialRecord {
            iteration: r.iteration,
            e_rms: r.e_rms,
            e_rms_noise_free: r.e_rms_noise_free,
            gain: r.gain,
            unix_ms: r.unix_ms,
            clamp: r.clamp,
            outcome: r.outcome,
            drive_status: r.drive_status,
            y_hash: r.y_hash,
        }
    }
}

impl From<AxisStatus> for current::AxisStatus {
    /// A protocol-7 server's axis has one task.
    fn from(s: AxisStatus) -> Self {
        current::AxisStatus {
            id: s.id,
            law: s.law,
            n: s.n,
            iteration: s.iteration,
            trials_done: s.trials_done,
            last_e_rms: s.last_e_rms,
            best_e_rms: s.best_e_rms,
            last_e_rms_noise_free: s.last_e_rms_noise_free,
            stages: s.stages,
            plant_online: s.plant_online,
            last_seen_unix_ms: s.last_seen_unix_ms,
            stopped: s.stopped,
            held: s.held,
            clamps: s.clamps,
            run: s.run,
            limits: s.limits,
            guard: s.guard,
            conflicts: s.conflicts,
            server: s.server,
            limited: s.limited,
            units: s.units,
            input_units: s.input_units,
            store_bytes: s.store_bytes,
            disk_free_bytes: s.disk_free_bytes,
            task: DEFAULT_TASK.to_string(),
            tasks: Default::default(),
        }
    }
}

impl From<current::AxisStatus> for AxisStatus {
    /// The tasks are left out: a protocol-7 peer drives the current one.
    fn from(s: current::AxisStatus) -> Self {
        AxisStatus {
            id: s.id,
            law: s.law,
            n: s.n,
            iteration: s.iteration,
            trials_done: s.trials_done,
            last_e_rms: s.last_e_rms,
            best_e_rms: s.best_e_rms,
            last_e_rms_noise_free: s.last_e_rms_noise_free,
            stages: s.stages,
            plant_online: s.plant_online,
            last_seen_unix_ms: s.last_seen_unix_ms,
            stopped: s.stopped,
            held: s.held,
            clamps: s.clamps,
            run: s.run,
            limits: s.limits,
            guard: s.guard,
            conflicts: s.conflicts,
            server: s.server,
            limited: s.limited,
            units: s.units,
            input_units: s.input_units,
            store_bytes: s.store_bytes,
            disk_free_bytes: s.disk_free_bytes,
        }
    }
}

/// Protocol 7's last error code: the codes after it in [`ErrorCode`] are newer.
const LAST_CODE: ErrorCode = ErrorCode::Busy;

fn known(code: ErrorCode) -> bool {
    code as u32 <= LAST_CODE as u32
}

impl TryFrom<Message> for current::Message {
    type Error = ProtoError;

    /// Every protocol-7 message means the same in protocol 8, on the axis's current task.
    /// Refused: an error code that protocol 7 does not have, which the shared enum would
    /// otherwise read as a newer code.
    fn try_from(msg: Message) -> Result<Self, ProtoError> {
        use current::Message as M;
        Ok(match msg {
            Message::TrialReport(m) => M::TrialReport(current::TrialReport {
                axis: m.axis,
                iteration: m.iteration,
                y: m.y,
                y_clean: m.y_clean,
                drive: m.drive,
                task: None,
            }),
            Message::InputRequest(m) => M::InputRequest(current::InputRequest {
                axis: m.axis,
                task: None,
            }),
            Message::NextInput(m) => M::NextInput(m),
            Message::ErrorReply(m) if !known(m.code) => {
                return Err(ProtoError::Malformed(format!(
                    "error code {} does not exist in protocol {VERSION}",
                    m.code
                )))
            }
            Message::ErrorReply(m) => M::ErrorReply(m),
            Message::StatusRequest(m) => M::StatusRequest(m),
            Message::AxisStatus(m) => M::AxisStatus(m.into()),
            Message::HistoryRequest(m) => M::HistoryRequest(m),
            Message::History(m) => M::History(current::History {
                axis: m.axis,
                records: m.records.into_iter().map(Into::into).collect(),
            }),
            Message::ExportRequest(m) => M::ExportRequest(current::ExportRequest {
                axis: m.axis,
                task: None,
            }),
            Message::CreateAxis(m) => M::CreateAxis(m),
            Message::ResetAxis(m) => M::ResetAxis(m),
            Message::Progress(m) => M::Progress(current::Progress {
                axis: m.axis,
                record: m.record.into(),
            }),
            Message::HoldAxis(m) => M::HoldAxis(m),
            Message::ResumeAxis(m) => M::ResumeAxis(m),
            Message::RunsRequest(m) => M::RunsRequest(m),
            Message::Runs(m) => M::Runs(m),
            Message::EventNotice(m) => M::EventNotice(m),
            Message::SignalsRequest(m) => M::SignalsRequest(m),
            Message::Signals(m) => M::Signals(m),
            Message::ConfigRequest(m) => M::ConfigRequest(current::ConfigRequest {
                axis: m.axis,
                task: None,
            }),
            Message::AxisDefinition(m) => M::AxisDefinition(m),
            Message::SetLimits(m) => M::SetLimits(m),
            Message::RemoveAxis(m) => M::RemoveAxis(m),
            Message::HandoverAxis(m) => M::HandoverAxis(m),
            Message::CreateAxisWithInput(m) => M::CreateAxisWithInput(m),
            Message::FrfRequest(m) => M::FrfRequest(m),
            Message::FrequencyResponse(m) => M::FrequencyResponse(m),
        })
    }
}

impl TryFrom<current::Message> for Message {
    type Error = ProtoError;

    /// What a protocol-7 peer can read of a protocol-8 message: the tasks left out, the new
    /// error code sent as `invalid-config` (its message still says what), and a message
    /// protocol 7 does not have refused. A report or request naming a task cannot come from
    /// a protocol-7 peer, so is never answered to one.
    fn try_from(msg: current::Message) -> Result<Self, ProtoError> {
        use current::Message as M;
        Ok(match msg {
            M::TrialReport(m) => Message::TrialReport(TrialReport {
                axis: m.axis,
                iteration: m.iteration,
                y: m.y,
                y_clean: m.y_clean,
                drive: m.drive,
            }),
            M::InputRequest(m) => Message::InputRequest(InputRequest { axis: m.axis }),
            M::NextInput(m) => Message::NextInput(m),
            M::ErrorReply(m) => Message::ErrorReply(ErrorReply {
                code: if known(m.code) {
                    m.code
                } else {
                    ErrorCode::InvalidConfig
                },
                message: m.message,
            }),
            M::StatusRequest(m) => Message::StatusRequest(m),
            M::AxisStatus(m) => Message::AxisStatus(m.into()),
            M::HistoryRequest(m) => Message::HistoryRequest(m),
            M::History(m) => Message::History(History {
                axis: m.axis,
                records: m.records.into_iter().map(Into::into).collect(),
            }),
            M::ExportRequest(m) => Message::ExportRequest(ExportRequest { axis: m.axis }),
            M::CreateAxis(m) => Message::CreateAxis(m),
            M::ResetAxis(m) => Message::ResetAxis(m),
            M::Progress(m) => Message::Progress(Progress {
                axis: m.axis,
                record: m.record.into(),
            }),
            M::HoldAxis(m) => Message::HoldAxis(m),
            M::ResumeAxis(m) => Message::ResumeAxis(m),
            M::RunsRequest(m) => Message::RunsRequest(m),
            M::Runs(m) => Message::Runs(m),
            M::EventNotice(m) => Message::EventNotice(m),
            M::SignalsRequest(m) => Message::SignalsRequest(m),
            M::Signals(m) => Message::Signals(m),
            M::ConfigRequest(m) => Message::ConfigRequest(ConfigRequest { axis: m.axis }),
            M::AxisDefinition(m) => Message::AxisDefinition(m),
            M::SetLimits(m) => Message::SetLimits(m),
            M::RemoveAxis(m) => Message::RemoveAxis(m),
            M::HandoverAxis(m) => Message::HandoverAxis(m),
            M::CreateAxisWithInput(m) => Message::CreateAxisWithInput(m),
            M::FrfRequest(m) => Message::FrfRequest(m),
            M::FrequencyResponse(m) => Message::FrequencyResponse(m),
            other @ (M::AddTask(_) | M::RemoveTask(_)) => {
                return Err(ProtoError::NotInVersion {
                    message: other.name(),
                    version: VERSION,
                })
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_after_the_last_known_one_is_mapped_for_protocol_7() {
        // A new code must be mapped, or a protocol-7 peer reads a code it lacks.
        for code in crate::messages::tests::all_error_codes() {
            let sent = Message::try_from(current::Message::from(ErrorReply {
                code,
                message: "m".into(),
            }))
            .unwrap();
            let Message::ErrorReply(reply) = sent else {
                panic!("not an ErrorReply");
            };
            assert!(
                known(reply.code),
                "{code} reaches protocol 7 as {}",
                reply.code
            );
            assert_eq!(reply.code == code, known(code), "{code}");
        }
    }
}

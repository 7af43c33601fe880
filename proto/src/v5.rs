//! Protocol 5, frozen: the messages a peer of the previous release sends and reads, so that a
//! server of this release answers it in its own version (README.md, "Upgrading"). Only the
//! types whose layout changed in protocol 6 are copied here, as they were; every other message
//! is shared with the current protocol, byte for byte. Nothing here may change: a change is a
//! new protocol, and then protocol 6 is frozen beside this one. The server's store schema 4
//! holds this [`AxisConfig`] too, and reads it from here.
//!
//! What protocol 6 changed: [`AxisConfig`] and [`AxisStatus`] gained `units` and
//! `input_units`, [`AxisStatus`] also `store_bytes` and `disk_free_bytes`; the messages
//! `CreateAxisWithInput`, `FrfRequest` and `FrequencyResponse` and the error code `no-model`
//! are new.

use serde::{Deserialize, Serialize};

use crate::error::ProtoError;
use crate::messages::{self as current, *};
use crate::safety::{Binding, ClampTotals, Guard, Hold, Limits};
use crate::spec::{DetectorConfig, LawSpec, ReferenceSpec, StageBounds};

/// The version these types are.
pub const VERSION: u16 = 5;

/// [`current::AxisConfig`] without units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisConfig {
    pub id: String,
    pub law: LawSpec,
    pub reference: ReferenceSpec,
    pub stages: StageBounds,
    pub stop: StopRule,
    pub limits: Limits,
    pub guard: Guard,
    pub detector: Option<DetectorConfig>,
}

/// [`current::AxisStatus`] without units and the store's disk.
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
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisDefinition {
    pub config: AxisConfig,
}

/// Protocol 5's messages, in its wire order (the variant index is the tag).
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
}

impl From<AxisConfig> for current::AxisConfig {
    /// A protocol-5 axis has no units.
    fn from(c: AxisConfig) -> Self {
        current::AxisConfig {
            id: c.id,
            law: c.law,
            reference: c.reference,
            stages: c.stages,
            stop: c.stop,
            limits: c.limits,
            guard: c.guard,
            detector: c.detector,
            units: None,
            input_units: None,
        }
    }
}

impl From<current::AxisConfig> for AxisConfig {
    /// The units are left out: a protocol-5 peer has nowhere to show them.
    fn from(c: current::AxisConfig) -> Self {
        AxisConfig {
            id: c.id,
            law: c.law,
            reference: c.reference,
            stages: c.stages,
            stop: c.stop,
            limits: c.limits,
            guard: c.guard,
            detector: c.detector,
        }
    }
}

impl From<current::AxisStatus> for AxisStatus {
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
        }
    }
}

impl From<AxisStatus> for current::AxisStatus {
    /// What a protocol-5 server said: no units, and nothing of its disk.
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
            units: None,
            input_units: None,
            store_bytes: None,
            disk_free_bytes: None,
        }
    }
}

impl TryFrom<Message> for current::Message {
    type Error = ProtoError;

    /// Every protocol-5 message means the same in protocol 6. Refused: an error code that
    /// protocol 5 does not have, which its shared enum would otherwise read as a protocol-6
    /// code.
    fn try_from(msg: Message) -> Result<Self, ProtoError> {
        use current::Message as M;
        Ok(match msg {
            Message::TrialReport(m) => M::TrialReport(m),
            Message::InputRequest(m) => M::InputRequest(m),
            Message::NextInput(m) => M::NextInput(m),
            Message::ErrorReply(m) if m.code == ErrorCode::NoModel => {
                return Err(ProtoError::Malformed(format!(
                    "error code {} does not exist in protocol {VERSION}",
                    m.code
                )))
            }
            Message::ErrorReply(m) => M::ErrorReply(m),
            Message::StatusRequest(m) => M::StatusRequest(m),
            Message::AxisStatus(m) => M::AxisStatus(m.into()),
            Message::HistoryRequest(m) => M::HistoryRequest(m),
            Message::History(m) => M::History(m),
            Message::ExportRequest(m) => M::ExportRequest(m),
            Message::CreateAxis(m) => M::CreateAxis(m.into()),
            Message::ResetAxis(m) => M::ResetAxis(m),
            Message::Progress(m) => M::Progress(m),
            Message::HoldAxis(m) => M::HoldAxis(m),
            Message::ResumeAxis(m) => M::ResumeAxis(m),
            Message::RunsRequest(m) => M::RunsRequest(m),
            Message::Runs(m) => M::Runs(m),
            Message::EventNotice(m) => M::EventNotice(m),
            Message::SignalsRequest(m) => M::SignalsRequest(m),
            Message::Signals(m) => M::Signals(m),
            Message::ConfigRequest(m) => M::ConfigRequest(m),
            Message::AxisDefinition(m) => M::AxisDefinition(current::AxisDefinition {
                config: m.config.into(),
            }),
            Message::SetLimits(m) => M::SetLimits(m),
            Message::RemoveAxis(m) => M::RemoveAxis(m),
            Message::HandoverAxis(m) => M::HandoverAxis(m),
        })
    }
}

impl TryFrom<current::Message> for Message {
    type Error = ProtoError;

    /// What a protocol-5 peer can read of a protocol-6 message: the new fields left out, an
    /// error code it does not know sent as `internal` (its message still says what), and a
    /// message protocol 5 does not have refused.
    fn try_from(msg: current::Message) -> Result<Self, ProtoError> {
        use current::Message as M;
        Ok(match msg {
            M::TrialReport(m) => Message::TrialReport(m),
            M::InputRequest(m) => Message::InputRequest(m),
            M::NextInput(m) => Message::NextInput(m),
            M::ErrorReply(m) => Message::ErrorReply(ErrorReply {
                code: match m.code {
                    ErrorCode::NoModel => ErrorCode::Internal,
                    code => code,
                },
                message: m.message,
            }),
            M::StatusRequest(m) => Message::StatusRequest(m),
            M::AxisStatus(m) => Message::AxisStatus(m.into()),
            M::HistoryRequest(m) => Message::HistoryRequest(m),
            M::History(m) => Message::History(m),
            M::ExportRequest(m) => Message::ExportRequest(m),
            M::CreateAxis(m) => Message::CreateAxis(m.into()),
            M::ResetAxis(m) => Message::ResetAxis(m),
            M::Progress(m) => Message::Progress(m),
            M::HoldAxis(m) => Message::HoldAxis(m),
            M::ResumeAxis(m) => Message::ResumeAxis(m),
            M::RunsRequest(m) => Message::RunsRequest(m),
            M::Runs(m) => Message::Runs(m),
            M::EventNotice(m) => Message::EventNotice(m),
            M::SignalsRequest(m) => Message::SignalsRequest(m),
            M::Signals(m) => Message::Signals(m),
            M::ConfigRequest(m) => Message::ConfigRequest(m),
            M::AxisDefinition(m) => Message::AxisDefinition(AxisDefinition {
                config: m.config.into(),
            }),
            M::SetLimits(m) => Message::SetLimits(m),
            M::RemoveAxis(m) => Message::RemoveAxis(m),
            M::HandoverAxis(m) => Message::HandoverAxis(m),
            other @ (M::CreateAxisWithInput(_) | M::FrfRequest(_) | M::FrequencyResponse(_)) => {
                return Err(ProtoError::NotInVersion {
                    message: other.name(),
                    version: VERSION,
                })
            }
        })
    }
}

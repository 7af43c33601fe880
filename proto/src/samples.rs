//! Sample messages: one or more of every variant, exercising every nested type and enum
//! variant. The codec's tests pin them; `samples::json()` hands them, with their encoding, to
//! peers in other languages (the Python package's tests), so that both sides check the same
//! bytes. Not part of the API: behind the `samples` feature.

use crate::drive::DriveReport;
use crate::messages::*;
use crate::safety::*;
use crate::spec::{
    DetectorConfig, FrfSpec, GainSpec, InversionSpec, LawSpec, LiftedSpec, ReferenceSpec, Schedule,
    StageBounds, SweepEnd,
};
use crate::tasks::{AddTask, RemoveTask, TaskList, TaskStart, TaskSummary};

pub(crate) fn gain() -> GainSummary {
    GainSummary {
        iteration_gain: 0.5,
        min: 0.1,
        mean: 0.4,
        max: 0.5,
        bins_updated: 999,
    }
}

pub(crate) fn record(iteration: u64) -> TrialRecord {
    TrialRecord {
        iteration,
        e_rms: 0.25 / iteration as f64,
        e_rms_noise_free: Some(0.125),
        gain: Some(gain()),
        unix_ms: 1_700_000_000_000 + iteration,
        clamp: iteration.is_multiple_of(2).then_some(clamp()),
        outcome: match iteration % 5 {
            0 => TrialOutcome::Learned,
            1 => TrialOutcome::Tripped,
            2 => TrialOutcome::Held,
            3 => TrialOutcome::Restarted,
            _ => TrialOutcome::Failed,
        },
        drive_status: iteration.is_multiple_of(3).then_some(0x8001),
        y_hash: (iteration != 1).then_some(0x0123_4567_89ab_cdef ^ iteration),
        task: (iteration % 3) as u32,
        task_start: match iteration % 4 {
            0 => None,
            1 => Some(TaskStart::Resumed),
            2 => Some(TaskStart::Warm {
                modelled_bins: 90,
                excited_bins: 101,
            }),
            _ => Some(TaskStart::Fresh),
        },
    }
}

pub(crate) fn drive() -> DriveReport {
    DriveReport {
        status: 0x8001,
        failed: true,
        started_unix_ns: Some(1_700_000_000_000_000_123),
        timestamps: Some(vec![0.0, 1e-3]),
        message: "e-stop".into(),
    }
}

pub(crate) fn clamp() -> ClampSummary {
    ClampSummary {
        samples: 12,
        max_shift: 0.75,
        rms_shift: 0.125,
    }
}

pub(crate) fn hold(reason: HoldReason) -> Hold {
    Hold {
        reason,
        trial: 17,
        rollback_to: Some(12),
        unix_ms: 1_700_000_000_000,
    }
}

pub(crate) fn inversion(name: &str, schedule: Schedule) -> LawSpec {
    LawSpec::Inversion(InversionSpec {
        name: name.into(),
        gain: GainSpec {
            schedule,
            floor: 0.0,
            raised_cosine_eps: None,
            threshold_rel: 1e-9,
        },
    })
}

pub(crate) fn frf(name: &str) -> LawSpec {
    LawSpec::Frf(FrfSpec {
        name: name.into(),
        gain: GainSpec {
            schedule: Schedule::Power { alpha: 0.7 },
            floor: 0.01,
            raised_cosine_eps: Some(0.05),
            threshold_rel: 1e-9,
        },
        forgetting: 0.99,
    })
}

pub(crate) fn lifted(name: &str) -> LawSpec {
    LawSpec::Lifted(LiftedSpec {
        name: name.into(),
        gain: GainSpec {
            schedule: Schedule::Harmonic,
            floor: 0.0,
            raised_cosine_eps: None,
            threshold_rel: 1e-9,
        },
        taps: 128,
        regularisation: 1e-3,
    })
}

pub(crate) fn config(law: LawSpec, reference: ReferenceSpec) -> AxisConfig {
    AxisConfig {
        id: "axis-1".into(),
        law,
        reference,
        stages: StageBounds::default(),
        stop: StopRule {
            max_trials: Some(1000),
            target_rms: None,
        },
        limits: Limits {
            u_min: Some(-2.0),
            u_max: Some(2.0),
            max_slew: None,
            max_change_rms: Some(0.5),
            boundary: Some(Boundary::Periodic),
            u_rest: None,
        },
        guard: Guard {
            diverge_factor: Some(3.0),
            abort_rms: None,
            gain_drop: Some(10.0),
        },
        detector: Some(DetectorConfig::default()),
        units: Some("mm".into()),
        input_units: None,
    }
}

/// One or more of every variant, in index order, exercising every spec enum variant.
pub fn messages() -> Vec<Message> {
    vec![
        TrialReport {
            axis: "x".into(),
            iteration: 3,
            y: vec![0.5, -1.0, 2.25],
            y_clean: Some(vec![0.5, -1.0, 2.0]),
            drive: None,
            task: None,
        }
        .into(),
        TrialReport {
            axis: "x".into(),
            iteration: 4,
            y: vec![0.5, -1.0],
            y_clean: None,
            drive: Some(drive()),
            task: Some("pick".into()),
        }
        .into(),
        InputRequest {
            axis: "x".into(),
            task: None,
        }
        .into(),
        InputRequest {
            axis: "x".into(),
            task: Some("place".into()),
        }
        .into(),
        NextInput {
            axis: "x".into(),
            iteration: 4,
            u: vec![1.0, 2.0, 3.0],
            gain: Some(gain()),
            e_rms: Some(0.3),
            clamp: Some(clamp()),
            held: Some(hold(HoldReason::Aborted {
                e_rms: 9.0,
                abort_rms: 5.0,
            })),
        }
        .into(),
        NextInput {
            axis: "x".into(),
            iteration: 1,
            u: vec![1.0],
            gain: None,
            e_rms: None,
            clamp: None,
            held: None,
        }
        .into(),
        ErrorReply {
            code: ErrorCode::FutureIteration,
            message: "iteration 9 > current 4".into(),
        }
        .into(),
        StatusRequest {
            axis: Some("x".into()),
        }
        .into(),
        AxisStatus {
            id: "x".into(),
            law: "ag-mfiic".into(),
            n: 2000,
            iteration: 4,
            trials_done: 3,
            last_e_rms: Some(0.3),
            best_e_rms: Some(0.2),
            last_e_rms_noise_free: None,
            stages: StageMeans {
                e1: Some(0.4),
                e2: None,
                e3: None,
            },
            plant_online: true,
            last_seen_unix_ms: Some(1_700_000_000_000),
            stopped: Some("max-trials".into()),
            held: Some(hold(HoldReason::Manual)),
            clamps: ClampTotals {
                inputs: 3,
                samples: 40,
                max_shift: 1.5,
            },
            run: 2,
            limits: Limits {
                u_min: None,
                u_max: Some(1.0),
                max_slew: Some(0.1),
                max_change_rms: None,
                boundary: Some(Boundary::FromRest),
                u_rest: Some(-0.25),
            },
            guard: Guard {
                diverge_factor: None,
                abort_rms: Some(5.0),
                gain_drop: None,
            },
            conflicts: 2,
            server: "main".into(),
            limited: Some(Binding {
                u_min: false,
                u_max: true,
                max_slew: true,
                max_change_rms: false,
            }),
            units: Some("mm".into()),
            input_units: Some("V".into()),
            store_bytes: Some(114_200_000),
            disk_free_bytes: None,
            task: "pick".into(),
            tasks: TaskList(vec![
                TaskSummary {
                    id: 0,
                    name: "default".into(),
                    trials: 3,
                    last_e_rms: Some(0.3),
                    best_e_rms: Some(0.2),
                },
                TaskSummary {
                    id: 2,
                    name: "pick".into(),
                    trials: 0,
                    last_e_rms: None,
                    best_e_rms: None,
                },
            ]),
        }
        .into(),
        HistoryRequest {
            axis: "x".into(),
            from: 1,
            to: Some(10),
            run: Some(1),
        }
        .into(),
        History {
            axis: "x".into(),
            records: vec![record(1), record(2)],
        }
        .into(),
        ExportRequest {
            axis: "x".into(),
            task: Some("pick".into()),
        }
        .into(),
        config(
            inversion("ag-mfiic", Schedule::Harmonic),
            ReferenceSpec::paper_chirp(100.0),
        )
        .into(),
        config(
            frf("mine"),
            ReferenceSpec::Samples {
                sample_period: 1e-3,
                values: vec![0.0, 1.0],
            },
        )
        .into(),
        config(lifted("ag-lifted"), ReferenceSpec::paper_chirp(100.0)).into(),
        config(
            inversion("mfiic", Schedule::Constant { c: 1.0 }),
            ReferenceSpec::Chirp {
                amplitude: 1.0,
                f0: 0.0,
                f1: 50.0,
                n: 2000,
                sample_period: 1e-3,
                sweep_end: SweepEnd::LastSample,
            },
        )
        .into(),
        ResetAxis { axis: "x".into() }.into(),
        Progress {
            axis: "x".into(),
            record: record(7),
        }
        .into(),
        HoldAxis { axis: "x".into() }.into(),
        ResumeAxis { axis: "x".into() }.into(),
        RunsRequest { axis: "x".into() }.into(),
        Runs {
            axis: "x".into(),
            runs: vec![
                RunSummary {
                    run: 1,
                    law: "mfiic".into(),
                    trials: 300,
                    best_e_rms: Some(0.01),
                    last_e_rms: Some(0.02),
                    archived_unix_ms: Some(1_700_000_000_000),
                },
                RunSummary {
                    run: 2,
                    law: "ag-mfiic".into(),
                    trials: 0,
                    best_e_rms: None,
                    last_e_rms: None,
                    archived_unix_ms: None,
                },
            ],
        }
        .into(),
        EventNotice {
            axis: "x".into(),
            event: AxisEvent::Held(hold(HoldReason::Diverged {
                e_rms: 0.9,
                best_e_rms: 0.1,
                diverge_factor: 3.0,
            })),
        }
        .into(),
        EventNotice {
            axis: "x".into(),
            event: AxisEvent::Held(hold(HoldReason::GainDropped {
                gain: 1e-7,
                estimate: 0.98,
                gain_drop: 10.0,
            })),
        }
        .into(),
        EventNotice {
            axis: "x".into(),
            event: AxisEvent::Resumed {
                iteration: 18,
                unix_ms: 1,
            },
        }
        .into(),
        EventNotice {
            axis: "x".into(),
            event: AxisEvent::Reset {
                archived: 1,
                unix_ms: 2,
            },
        }
        .into(),
        EventNotice {
            axis: "x".into(),
            event: AxisEvent::PlantChanged {
                trial: 502,
                unix_ms: 3,
            },
        }
        .into(),
        EventNotice {
            axis: "x".into(),
            event: AxisEvent::Conflict {
                trial: 5,
                conflicts: 2,
                unix_ms: 4,
            },
        }
        .into(),
        SignalsRequest {
            axis: "x".into(),
            run: Some(1),
            iteration: 7,
        }
        .into(),
        Signals {
            axis: "x".into(),
            run: 1,
            iteration: 7,
            sample_period: 1e-3,
            reference: vec![0.0, 1.0],
            u: vec![0.5, 2.0],
            y: vec![0.25, 0.75],
            drive: Some(drive()),
        }
        .into(),
        ConfigRequest {
            axis: "x".into(),
            task: Some("place".into()),
        }
        .into(),
        AxisDefinition {
            config: config(lifted("ag-lifted"), ReferenceSpec::paper_chirp(100.0)),
        }
        .into(),
        SetLimits {
            axis: "x".into(),
            limits: Limits {
                u_min: Some(-1.0),
                u_max: Some(1.0),
                max_slew: Some(0.05),
                max_change_rms: Some(0.1),
                boundary: Some(Boundary::FromRest),
                u_rest: None,
            },
            guard: Guard {
                diverge_factor: Some(3.0),
                abort_rms: Some(2.0),
                gain_drop: Some(10.0),
            },
        }
        .into(),
        RemoveAxis { axis: "x".into() }.into(),
        HandoverAxis {
            axis: "x".into(),
            to: "shard-b".into(),
        }
        .into(),
        CreateAxisWithInput {
            config: config(frf("ag-frf"), ReferenceSpec::paper_chirp(100.0)),
            initial_input: vec![0.0, 0.5, -0.25],
        }
        .into(),
        FrfRequest { axis: "x".into() }.into(),
        FrequencyResponse {
            axis: "x".into(),
            law: "ag-frf".into(),
            n: 4,
            sample_period: 1e-3,
            trials: 12.0,
            bins: vec![
                FrfBin {
                    response: Some((0.5, -0.25)),
                    variance: 1e-4,
                },
                FrfBin {
                    response: None,
                    variance: 0.0,
                },
                FrfBin {
                    response: Some((-0.125, 0.0)),
                    variance: 0.0,
                },
            ],
        }
        .into(),
        AddTask {
            axis: "x".into(),
            name: "place".into(),
            reference: ReferenceSpec::paper_chirp(100.0),
        }
        .into(),
        RemoveTask {
            axis: "x".into(),
            name: "place".into(),
        }
        .into(),
    ]
}

/// Every sample as JSON: `[{"name": variant, "hex": encoding, "value": serde JSON of the
/// message}, …]` in [`messages`] order, for peers in other languages to decode and re-encode.
pub fn json() -> String {
    let items: Vec<serde_json::Value> = messages()
        .iter()
        .map(|msg| {
            let bytes = crate::codec::encode(msg).expect("every sample encodes");
            let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
            serde_json::json!({ "name": msg.name(), "hex": hex, "value": msg })
        })
        .collect();
    serde_json::to_string_pretty(&items).expect("samples serialise to JSON")
}

/// The previous release's samples as it encoded them (tests/fixtures/README.md says where they
/// come from): each message's name and its protocol-7 payload.
pub fn previous_release() -> Vec<(String, Vec<u8>)> {
    let text = include_str!("../tests/fixtures/v7-samples.json");
    let items: Vec<serde_json::Value> =
        serde_json::from_str(text).expect("the protocol-7 samples are JSON");
    items
        .iter()
        .map(|item| {
            let hex = item["hex"].as_str().expect("each sample has its hex");
            let bytes = (0..hex.len())
                .step_by(2)
                .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).expect("hex digits"))
                .collect();
            let name = item["name"].as_str().expect("each sample has its name");
            (name.to_string(), bytes)
        })
        .collect()
}

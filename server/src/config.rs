//! The server's TOML configuration file.
//!
//! ```toml
//! namespace = "ilc"
//! name = "shard-a"                  # unique per namespace; default "main"
//! state_dir = "./ilc-state"
//! durability = "immediate"          # or "relaxed" (simulation studies only)
//! keep_signals = true               # each trial's u, y and drive report (16·N bytes a trial)
//! metrics_listen = "127.0.0.1:9464" # Prometheus endpoint (crate::metrics); off by default
//!
//! [retention]                       # which of them stay (crate::store::retention); defaults:
//! signals_last = 1000               # the last 1000 trials of the run in progress,
//! signals_every = 100               # every 100th of the last signals_every_for = 100000,
//!                                   # trial 1, the best and every fault;
//! archived_runs = 20                # the newest 20 archived runs (their history stays)
//!
//! [zenoh]
//! mode = "peer"
//! listen = ["tcp/127.0.0.1:7447"]
//!
//! [[axis]]                          # the one axis grammar (ilc_core::axis), as axis create --file
//! id = "x"
//! law = { preset = "nliic", eps = 268.0 }    # or law = "ag-mfiic"; fields of ilc_core::law::grammar
//! reference = { kind = "chirp", amplitude = 1.0, f0 = 0.0, f1 = 100.0, n = 2000, sample_period = 0.001 }
//! max_trials = 1000
//! retention = { signals_last = 5000 }       # the server's own: what of [retention] it changes
//!
//! [[axis]]                          # an axis of several tasks (crate::tasks): each names its
//! id = "y"                          # reference; the first is the axis's, the rest share its
//! [[axis.task]]                     # N and T. Without any, the axis has one task, "default".
//! name = "pick"
//! reference = { kind = "chirp", amplitude = 1.0, f0 = 0.0, f1 = 100.0, n = 2000 }
//! [[axis.task]]
//! name = "place"
//! reference = { csv = "place.csv", sample_period = 0.001 }
//! ```
//!
//! `server/ilc-server.example.toml` documents every field.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use ilc_core::axis::{AxisParams, ReferenceParams};
use ilc_link::{Exposure, LinkConfig, Mode};
use ilc_proto::{AxisConfig, ReferenceSpec, DEFAULT_NAMESPACE};
use serde::Deserialize;

use crate::axis::Axis;
use crate::committer::Durability;
use crate::error::chain;
use crate::store::retention::{Overrides, Retention, Rules};
use crate::Error;

/// The configuration used when no file is given.
pub const DEFAULT_CONFIG: &str = r#"
namespace = "ilc"
state_dir = "./ilc-state"

[zenoh]
mode = "peer"
listen = ["tcp/127.0.0.1:7447"]
"#;

/// How a server is allowed to listen on or connect to more than loopback without
/// authentication (see [`ilc_link::Exposure`]); named by the refusal.
pub const ALLOW_UNAUTHENTICATED: &str =
    "allow_unauthenticated = true under [zenoh] in the server file, or --allow-unauthenticated";

/// [`ServerConfig::name`] unless the file says otherwise.
pub const DEFAULT_SERVER_NAME: &str = "main";

/// A loaded configuration, ready to start a server with.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// The server's name in its liveliness and owner tokens, unique in the namespace: a
    /// second server of the same name is refused at start-up, and of two servers claiming an
    /// axis at the same moment the one whose name sorts first serves it.
    pub name: String,
    pub link: LinkConfig,
    pub state_dir: PathBuf,
    pub durability: Durability,
    /// Axes to create at start-up unless the store already has them.
    pub axes: Vec<AxisConfig>,
    /// Most axes the server holds; a create beyond it is refused (`too-many-axes`).
    pub max_axes: usize,
    /// Store every accepted trial's u, y and drive report for `SignalsRequest` (16·N bytes a
    /// trial plus the drive's report, see `store/signals.rs`); on by default.
    pub keep_signals: bool,
    /// Which trials' signals stay (`[retention]`, and an axis's own `retention = { … }`; see
    /// [`crate::store::retention`]).
    pub retention: Rules,
    /// Where the Prometheus endpoint listens ([`crate::metrics`]); off without it.
    pub metrics_listen: Option<SocketAddr>,
    /// The tasks of each axis whose table lists `[[axis.task]]`, by axis id.
    pub tasks: BTreeMap<String, FileTasks>,
}

/// An axis's `[[axis.task]]` tables: the first task's name (its reference is the axis's), and
/// the others.
#[derive(Debug, Clone, PartialEq)]
pub struct FileTasks {
    pub first: String,
    pub more: Vec<(String, ReferenceSpec)>,
}

/// A configured axis, new in run `run`, with the tasks its file lists.
pub fn new_axis(config: AxisConfig, tasks: Option<&FileTasks>, run: u64) -> Result<Axis, Error> {
    let mut axis = Axis::create_in_run(config, run)?;
    if let Some(tasks) = tasks {
        axis.name_first_task(&tasks.first)?;
        tasks.add_missing(&mut axis)?;
    }
    Ok(axis)
}

impl ServerConfig {
    /// The configured axes, each with its tasks.
    pub fn configured(&self) -> Vec<(AxisConfig, Option<FileTasks>)> {
        self.axes
            .iter()
            .map(|c| (c.clone(), self.tasks.get(&c.id).cloned()))
            .collect()
    }
}

impl FileTasks {
    /// Adds to a stored axis the tasks of the file it lacks, by name; returns how many.
    pub fn add_missing(&self, axis: &mut Axis) -> Result<usize, Error> {
        let mut added = 0;
        for (name, reference) in &self.more {
            if axis.has_task(name) {
                continue;
            }
            axis.add_task(name, reference.clone())?;
            added += 1;
        }
        Ok(added)
    }
}

/// One `[[axis.task]]` table as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskTable {
    name: String,
    reference: ReferenceParams,
}

/// [`ServerConfig::max_axes`] unless the file says otherwise: each learned axis holds about
/// 170 KB at N = 2000, so 1024 of them fit in a few hundred MB.
pub const DEFAULT_MAX_AXES: usize = 1024;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileConfig {
    #[serde(default = "default_namespace")]
    namespace: String,
    name: Option<String>,
    state_dir: PathBuf,
    #[serde(default)]
    durability: Durability,
    max_axes: Option<usize>,
    #[serde(default = "keep_signals_default")]
    keep_signals: bool,
    #[serde(default)]
    retention: Retention,
    metrics_listen: Option<String>,
    #[serde(default)]
    zenoh: ZenohSection,
    /// Split by [`AxisSection::read`]: the axis grammar denies every field it lacks.
    #[serde(default)]
    axis: Vec<toml::Table>,
}

fn keep_signals_default() -> bool {
    true
}

fn default_namespace() -> String {
    DEFAULT_NAMESPACE.to_string()
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ZenohSection {
    mode: Option<Mode>,
    #[serde(default)]
    listen: Vec<String>,
    #[serde(default)]
    connect: Vec<String>,
    /// Zenoh's own json5 file, relative to this file.
    config_file: Option<PathBuf>,
    timeout_ms: Option<u64>,
    /// Listen on or connect to more than loopback with nobody authenticated.
    #[serde(default)]
    allow_unauthenticated: bool,
}

/// An `[[axis]]` table: an axis in the one axis grammar (`ilc_core::axis`, the table `axis
/// create --file` reads), and what of the server's `[retention]` it changes, which the store
/// keeps and no `CreateAxis` carries.
struct AxisSection {
    params: AxisParams,
    retention: Option<Overrides>,
    tasks: Vec<(String, ReferenceParams)>,
}

impl AxisSection {
    /// The table's two parts; a relative CSV reference is taken from `base`.
    fn read(mut table: toml::Table, base: &Path) -> Result<AxisSection, String> {
        let message = |e: toml::de::Error| e.message().to_string();
        let retention = table
            .remove("retention")
            .map(toml::Value::try_into)
            .transpose()
            .map_err(|e| format!("retention: {}", message(e)))?;
        let tasks: Vec<TaskTable> = table
            .remove("task")
            .map(toml::Value::try_into)
            .transpose()
            .map_err(|e| format!("task: {}", message(e)))?
            .unwrap_or_default();
        let mut params: AxisParams = toml::Value::Table(table).try_into().map_err(message)?;
        let mut tasks: Vec<(String, ReferenceParams)> =
            tasks.into_iter().map(|t| (t.name, t.reference)).collect();
        if let Some((name, first)) = tasks.first_mut() {
            if params.reference != ReferenceParams::default() {
                return Err(format!(
                    "the axis has a reference and [[axis.task]] tables: give its first task's \
                     reference ({name:?}) in the task's table alone"
                ));
            }
            params.reference = std::mem::take(first);
        }
        let params = params.in_dir(base);
        for (_, reference) in &mut tasks {
            *reference = std::mem::take(reference).in_dir(base);
        }
        Ok(AxisSection {
            params,
            retention,
            tasks,
        })
    }
}

impl ServerConfig {
    /// Reads and checks `path`. Errors name the file and the field.
    pub fn load(path: &Path) -> Result<ServerConfig, Error> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::File {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        ServerConfig::parse(&text, base).map_err(|message| Error::File {
            path: path.display().to_string(),
            message,
        })
    }

    /// The embedded default: namespace `ilc`, listen on tcp/127.0.0.1:7447, state in
    /// `./ilc-state`, no axes.
    pub fn embedded_default() -> ServerConfig {
        ServerConfig::parse(DEFAULT_CONFIG, Path::new(".")).expect("the default config parses")
    }

    /// Parses TOML text; relative paths are taken from `base` ([`under`]).
    pub fn parse(text: &str, base: &Path) -> Result<ServerConfig, String> {
        let file: FileConfig = toml::from_str(text).map_err(|e| e.to_string())?;
        let name = file.name.unwrap_or_else(|| DEFAULT_SERVER_NAME.to_string());
        ilc_proto::validate_server_name(&name).map_err(|e| format!("name: {e}"))?;
        let z = file.zenoh;
        let link = LinkConfig {
            namespace: file.namespace,
            mode: z.mode.unwrap_or(Mode::Peer),
            connect: z.connect,
            listen: z.listen,
            zenoh_config: z.config_file.map(|p| under(base, p)),
            cfg: Vec::new(),
            timeout: z
                .timeout_ms
                .map_or(ilc_link::DEFAULT_TIMEOUT, Duration::from_millis),
            exposure: if z.allow_unauthenticated {
                Exposure::Allowed
            } else {
                Exposure::Refused {
                    setting: ALLOW_UNAUTHENTICATED,
                }
            },
        };
        file.retention.validate()?;
        let mut retention = Rules {
            default: file.retention,
            ..Rules::default()
        };
        let mut tasks = BTreeMap::new();
        let axes = file
            .axis
            .into_iter()
            .enumerate()
            .map(|(i, table)| {
                let which = match table.get("id").and_then(toml::Value::as_str) {
                    Some(id) => format!("axis[{i}] ({id:?})"),
                    None => format!("axis[{i}]"),
                };
                let at = |m: String| format!("{which}: {m}");
                let section = AxisSection::read(table, base).map_err(at)?;
                let config = ilc_core::axis::resolve(&section.params).map_err(|e| at(chain(&e)))?;
                if let Some(own) = section.retention {
                    let rule = own.over(file.retention);
                    rule.validate().map_err(at)?;
                    retention.axes.insert(config.id.clone(), rule);
                }
                if let Some(((first, _), more)) = section.tasks.split_first() {
                    let more = more
                        .iter()
                        .map(|(name, reference)| {
                            let spec = ilc_core::axis::reference_spec(reference)
                                .map_err(|e| at(format!("task {name:?}: {}", chain(&e))))?;
                            Ok((name.clone(), spec))
                        })
                        .collect::<Result<_, String>>()?;
                    let first = first.clone();
                    tasks.insert(config.id.clone(), FileTasks { first, more });
                }
                Ok(config)
            })
            .collect::<Result<Vec<AxisConfig>, String>>()?;
        for (i, a) in axes.iter().enumerate() {
            if axes[..i].iter().any(|b| b.id == a.id) {
                return Err(format!("axis id {:?} appears twice", a.id));
            }
        }
        let max_axes = file.max_axes.unwrap_or(DEFAULT_MAX_AXES);
        if max_axes == 0 || axes.len() > max_axes {
            return Err(format!(
                "max_axes = {max_axes}, but the file lists {} axes (max_axes must be at least 1 \
                 and at least the number of [[axis]] tables)",
                axes.len()
            ));
        }
        Ok(ServerConfig {
            name,
            link,
            state_dir: under(base, file.state_dir),
            durability: file.durability,
            axes,
            max_axes,
            keep_signals: file.keep_signals,
            retention,
            metrics_listen: file
                .metrics_listen
                .as_deref()
                .map(parse_metrics_listen)
                .transpose()
                .map_err(|e| format!("metrics_listen: {e}"))?,
            tasks,
        })
    }
}

/// A `metrics_listen` value: an IP address and a port, as `127.0.0.1:9464` (port 0: any free
/// one). Host names are refused: what a name resolves to can change under a running server.
pub fn parse_metrics_listen(text: &str) -> Result<SocketAddr, String> {
    text.parse()
        .map_err(|_| format!("{text:?} is not an IP address and port (for example 127.0.0.1:9464)"))
}

/// `path` taken from `base` (an absolute `path` stands), without `.` components, so that a
/// file's `./ilc-state` read from `.` is `ilc-state`, not `././ilc-state`.
fn under(base: &Path, path: impl AsRef<Path>) -> PathBuf {
    let joined: PathBuf = base
        .join(path)
        .components()
        .filter(|c| *c != std::path::Component::CurDir)
        .collect();
    if joined.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        joined
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ilc_core::law::grammar;
    use ilc_proto::{LawSpec, ReferenceSpec, StageBounds};

    const EXAMPLE: &str = include_str!("../ilc-server.example.toml");

    #[test]
    fn example_file_parses() {
        let c = ServerConfig::parse(EXAMPLE, Path::new("/etc/ilc")).unwrap();
        assert_eq!(c.link.namespace, "ilc");
        assert_eq!(c.link.mode, Mode::Peer);
        assert_eq!(c.link.listen, ["tcp/127.0.0.1:7447"]);
        assert_eq!(c.state_dir, Path::new("/etc/ilc/ilc-state"));
        assert_eq!(c.durability, Durability::Immediate);
        assert!(c.keep_signals);
        assert_eq!(c.axes.len(), 3);
        assert_eq!(c.axes[0].law, grammar::preset("ag-mfiic").unwrap());
        assert_eq!(c.axes[0].stop.max_trials, Some(1000));
        assert_eq!(c.axes[0].reference, ReferenceSpec::paper_chirp(100.0));
        assert_eq!(c.axes[1].law, grammar::nliic(268.0));
        assert_eq!(c.axes[1].stages, StageBounds::default());
        assert_eq!(
            c.axes[0].limits.boundary,
            Some(ilc_proto::Boundary::FromRest)
        );
        assert_eq!(c.axes[0].limits.rest(), Some(0.0));
        assert_eq!(c.axes[0].guard.gain_drop, Some(10.0));
        for (config, tasks) in c.configured() {
            new_axis(config, tasks.as_ref(), 1).unwrap();
        }
        // Axis pp: two tasks, the first one's reference the axis's.
        let pp = new_axis(c.axes[2].clone(), c.tasks.get("pp"), 1).unwrap();
        let names: Vec<String> = pp.status().tasks.0.into_iter().map(|t| t.name).collect();
        assert_eq!(names, ["pick", "place"]);
        assert_eq!(pp.task(), "pick");
        assert_eq!(c.axes[2].reference, ReferenceSpec::paper_chirp(100.0));
    }

    #[test]
    fn tasks_are_read_and_bad_ones_refused_naming_them() {
        let tasks = |extra: &str| {
            ServerConfig::parse(
                &format!(
                    "state_dir = \"s\"\n[[axis]]\nid = \"a\"\n[[axis.task]]\nname = \"p\"\n\
                     reference = {{ f1 = 50.0, n = 16 }}\n{extra}"
                ),
                Path::new("/srv"),
            )
        };
        let c = tasks("[[axis.task]]\nname = \"q\"\nreference = { f1 = 20.0, n = 16 }").unwrap();
        let axis = new_axis(c.axes[0].clone(), c.tasks.get("a"), 1).unwrap();
        assert_eq!(axis.status().tasks.0.len(), 2);
        assert_eq!(axis.config().reference.len(), 16);
        // Another N, a bad name, a field the grammar lacks, and a reference given twice.
        let other_n = tasks("[[axis.task]]\nname = \"q\"\nreference = { n = 32 }").unwrap();
        let err = new_axis(other_n.axes[0].clone(), other_n.tasks.get("a"), 1)
            .err()
            .expect("another N is refused");
        assert!(
            err.to_string().contains("32") && err.to_string().contains("16"),
            "{err}"
        );
        let bad_name = tasks("[[axis.task]]\nname = \"q/r\"\nreference = {}").unwrap();
        let err = new_axis(bad_name.axes[0].clone(), bad_name.tasks.get("a"), 1)
            .err()
            .expect("a bad name is refused");
        assert!(err.to_string().contains("q/r"), "{err}");
        let err = tasks("[[axis.task]]\nname = \"q\"\nspeed = 2").unwrap_err();
        assert!(err.contains("speed"), "{err}");
        let err = ServerConfig::parse(
            "state_dir = \"s\"\n[[axis]]\nid = \"a\"\nreference = { n = 16 }\n\
             [[axis.task]]\nname = \"p\"\nreference = { n = 16 }",
            Path::new("/srv"),
        )
        .unwrap_err();
        assert!(err.contains("first task") && err.contains("\"p\""), "{err}");
    }

    /// README.md's factory layout starts its servers from these files.
    #[test]
    fn the_shipped_shard_files_parse_into_disjoint_shards() {
        let shards = [
            include_str!("../../deploy/shard-a.toml"),
            include_str!("../../deploy/shard-b.toml"),
        ]
        .map(|text| ServerConfig::parse(text, Path::new("/srv")).unwrap());
        assert_eq!(shards[0].name, "shard-a");
        assert_eq!(shards[1].name, "shard-b");
        for shard in &shards {
            assert_eq!(shard.link.mode, Mode::Client);
            assert_eq!(shard.axes.len(), 4);
        }
        let ids = |c: &ServerConfig| c.axes.iter().map(|a| a.id.clone()).collect::<Vec<_>>();
        assert_eq!(ids(&shards[0]), ["x0", "x1", "x2", "x3"]);
        assert_eq!(ids(&shards[1]), ["y0", "y1", "y2", "y3"]);
    }

    /// The example's limits are for a motor, not a toy: on the eq. 19 motor its axes learn to
    /// the noise floor, and the limits guard without binding on the learned inputs.
    #[test]
    fn the_example_axes_learn_to_the_floor_within_their_limits() {
        use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
        use ilc_core::trial_loop::{run_with, RunOptions};

        let c = ServerConfig::parse(EXAMPLE, Path::new("/etc/ilc")).unwrap();
        let noise = 0.1;
        // Axis x, the one the README's plant drives; y's NLIIC takes longer than 300 trials.
        for axis in c.axes.iter().filter(|a| a.id == "x") {
            let r = ilc_core::reference::samples(&axis.reference).unwrap();
            let plant = SimulatedPlant::new(
                TransferFunction::linear_motor(),
                TrialMode::Periodic,
                OutputNoise::new(noise, 1),
                r.len(),
            )
            .unwrap();
            let mut law = ilc_core::law::build(&axis.law, &r).unwrap();
            let options = RunOptions {
                limits: axis.limits,
                ..RunOptions::default()
            };
            let run = run_with(law.as_mut(), &plant, &r, 300, options).unwrap();
            let tail = &run.e_rms[200..];
            let mean = tail.iter().sum::<f64>() / tail.len() as f64;
            assert!(
                mean < 1.15 * noise,
                "axis {}: E_rms {mean:.4} over trials 201-300, floor {noise}",
                axis.id
            );
            assert!(
                run.clamps.inputs < 30,
                "axis {}: the limits bound {} of 300 inputs",
                axis.id,
                run.clamps.inputs
            );
        }
    }

    #[test]
    fn the_name_defaults_to_main_and_must_fit_a_key() {
        let parse = |text: &str| ServerConfig::parse(text, Path::new("."));
        assert_eq!(parse("state_dir = \"s\"").unwrap().name, "main");
        assert_eq!(
            parse("name = \"shard-a\"\nstate_dir = \"s\"").unwrap().name,
            "shard-a"
        );
        let err = parse("name = \"a/b\"\nstate_dir = \"s\"").unwrap_err();
        assert!(err.contains("name") && err.contains("\"a/b\""), "{err}");
    }

    #[test]
    fn allow_unauthenticated_is_off_unless_the_file_says_so() {
        let parse = |text: &str| ServerConfig::parse(text, Path::new(".")).unwrap();
        let refused = Exposure::Refused {
            setting: ALLOW_UNAUTHENTICATED,
        };
        assert_eq!(parse("state_dir = \"s\"").link.exposure, refused);
        assert_eq!(ServerConfig::embedded_default().link.exposure, refused);
        let allowed = parse("state_dir = \"s\"\n[zenoh]\nallow_unauthenticated = true");
        assert_eq!(allowed.link.exposure, Exposure::Allowed);
    }

    #[test]
    fn embedded_default_has_no_axes() {
        let c = ServerConfig::embedded_default();
        assert_eq!(c.link.listen, ["tcp/127.0.0.1:7447"]);
        assert_eq!(c.state_dir, Path::new("ilc-state"));
        assert!(c.axes.is_empty());
        assert!(c.keep_signals, "signals are kept unless the file says not");
        let off = ServerConfig::parse("state_dir = \"s\"\nkeep_signals = false", Path::new("."));
        assert!(!off.unwrap().keep_signals);
    }

    fn one_axis(extra: &str) -> Result<ServerConfig, String> {
        let text = format!(
            "state_dir = \"s\"\n[[axis]]\nid = \"x\"\n\
             reference = {{ kind = \"chirp\", amplitude = 1.0, f0 = 0.0, f1 = 10.0, n = 16, sample_period = 0.001 }}\n{extra}"
        );
        ServerConfig::parse(&text, Path::new("."))
    }

    #[test]
    fn law_presets_take_parameters() {
        let c = one_axis("law = { name = \"ag-mfiic\", floor = 0.1, alpha = 0.5 }").unwrap();
        let LawSpec::Inversion(law) = &c.axes[0].law else {
            panic!("an inversion law")
        };
        assert_eq!(law.gain.schedule, ilc_proto::Schedule::Power { alpha: 0.5 });
        assert_eq!(law.gain.floor, 0.1);
        let c = one_axis(
            "law = { name = \"mine\", family = \"frf\", forgetting = 0.9, schedule = \"harmonic\" }",
        )
        .unwrap();
        let LawSpec::Frf(law) = &c.axes[0].law else {
            panic!("an frf law")
        };
        assert_eq!((law.name.as_str(), law.forgetting), ("mine", 0.9));
    }

    #[test]
    fn errors_name_the_field() {
        let err = one_axis("law = \"nliic\"").unwrap_err();
        assert!(
            err.contains("axis[0]") && err.contains("law") && err.contains("eps"),
            "{err}"
        );
        let err = one_axis("law = \"bogus\"").unwrap_err();
        assert!(err.contains("bogus") && err.contains("presets"), "{err}");
        let err = one_axis("law = { name = \"mfiic\", c = 2 }").unwrap_err();
        assert!(err.contains("`c`"), "{err}");
        let err = one_axis("law = { name = \"mfiic\", forgetting = 0.9 }").unwrap_err();
        assert!(err.contains("forgetting") && err.contains("frf"), "{err}");
        let err = one_axis("law = \"mfiic\"\ncolour = 1").unwrap_err();
        assert!(err.contains("colour"), "{err}");
        let err = ServerConfig::parse("state_dir = \"s\"\ndurability = \"fast\"", Path::new("."))
            .unwrap_err();
        assert!(err.contains("durability") || err.contains("fast"), "{err}");
    }

    #[test]
    fn boundary_and_gain_drop_are_read_and_bad_ones_refused_naming_them() {
        let c = one_axis(
            "law = \"mfiic\"\nlimits = { max_slew = 0.1, boundary = \"periodic\" }\n\
             guard = { gain_drop = 20.0 }",
        )
        .unwrap();
        assert_eq!(
            c.axes[0].limits.boundary,
            Some(ilc_proto::Boundary::Periodic)
        );
        assert_eq!(c.axes[0].guard.gain_drop, Some(20.0));
        for (extra, name) in [
            ("limits = { boundary = \"loop\" }", "loop"),
            ("limits = { u_rest = 0.5 }", "u_rest"),
            (
                "limits = { u_max = 1.0, boundary = \"from-rest\", u_rest = 1.5 }",
                "u_rest = 1.5 is outside",
            ),
            ("guard = { gain_drop = 1.0 }", "gain_drop"),
        ] {
            let err = one_axis(&format!("law = \"mfiic\"\n{extra}")).unwrap_err();
            // A value of the wrong kind is TOML's own error, which points at its line instead.
            assert!(
                err.contains(name) && (err.contains("axis[0]") || err.contains("line ")),
                "{extra}: {err}"
            );
        }
    }

    #[test]
    fn retention_defaults_unless_told_and_a_rule_without_the_last_trial_is_refused() {
        let c = ServerConfig::parse("state_dir = \"s\"", Path::new(".")).unwrap();
        assert_eq!(c.retention, Rules::default());
        let c = ServerConfig::parse(
            "state_dir = \"s\"\n[retention]\nsignals_last = 5\nsignals_every = 0",
            Path::new("."),
        )
        .unwrap();
        let want = Retention {
            signals_last: 5,
            signals_every: 0,
            ..Retention::default()
        };
        assert_eq!(c.retention.default, want);
        let err = ServerConfig::parse(
            "state_dir = \"s\"\n[retention]\nsignals_last = 0",
            Path::new("."),
        )
        .unwrap_err();
        assert!(
            err.contains("retention.signals_last must be at least 1"),
            "{err}"
        );
        let err = ServerConfig::parse("state_dir = \"s\"\n[retention]\nkeep = 1", Path::new("."))
            .unwrap_err();
        assert!(err.contains("keep"), "{err}");
        let example = ServerConfig::parse(EXAMPLE, Path::new("/etc/ilc")).unwrap();
        assert_eq!(example.retention.default, Retention::default());
        // An axis's own table changes what it names of the server's rule; a bad one is
        // refused naming the axis.
        let own = one_axis("law = \"mfiic\"\nretention = { signals_last = 50 }").unwrap();
        let x = own.retention.for_axis("x");
        assert_eq!((x.signals_last, x.signals_every), (50, 100));
        assert_eq!(own.retention.for_axis("other"), Retention::default());
        let err = one_axis("law = \"mfiic\"\nretention = { signals_last = 0 }").unwrap_err();
        assert!(
            err.contains("axis[0]") && err.contains("retention.signals_last"),
            "{err}"
        );
    }

    #[test]
    fn units_are_read_and_bad_ones_refused_naming_them() {
        let c = one_axis("law = \"mfiic\"\nunits = \"µm\"\ninput_units = \"A\"").unwrap();
        assert_eq!(c.axes[0].units.as_deref(), Some("µm"));
        assert_eq!(c.axes[0].input_units.as_deref(), Some("A"));
        assert_eq!(one_axis("law = \"mfiic\"").unwrap().axes[0].units, None);
        for (extra, name) in [
            ("units = \"\"", "units must be 1 to 16 bytes"),
            (
                "units = \"millimetres per s\"",
                "units must be 1 to 16 bytes",
            ),
            ("input_units = \" V\"", "input_units must be printable"),
            ("units = \"m\\nm\"", "units must be printable"),
        ] {
            let err = one_axis(&format!("law = \"mfiic\"\n{extra}")).unwrap_err();
            assert!(
                err.contains(name) && err.contains("axis[0]"),
                "{extra}: {err}"
            );
        }
    }

    #[test]
    fn metrics_listen_is_an_ip_address_and_port_or_refused_by_name() {
        let parse = |v: &str| {
            ServerConfig::parse(
                &format!("state_dir = \"s\"\nmetrics_listen = \"{v}\""),
                Path::new("."),
            )
        };
        assert_eq!(
            parse("127.0.0.1:9464").unwrap().metrics_listen,
            Some("127.0.0.1:9464".parse().unwrap())
        );
        assert_eq!(ServerConfig::embedded_default().metrics_listen, None);
        for bad in ["localhost:9464", "127.0.0.1", ":9464", "127.0.0.1:99999"] {
            let err = parse(bad).unwrap_err();
            assert!(err.contains("metrics_listen") && err.contains(bad), "{err}");
        }
    }

    #[test]
    fn load_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, "state_dir = 3").unwrap();
        let err = ServerConfig::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("bad.toml") && err.contains("state_dir"),
            "{err}"
        );
    }

    #[test]
    fn csv_reference_is_read_relative_to_the_file() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("r.csv"), "r\n0.0\n1.0\n0.5\n").unwrap();
        let text = "state_dir = \"s\"\n[[axis]]\nid = \"x\"\nlaw = \"mfiic\"\n\
                    reference = { csv = \"r.csv\", sample_period = 0.01 }\n";
        let c = ServerConfig::parse(text, dir.path()).unwrap();
        assert_eq!(c.axes[0].reference.len(), 3);
    }
}

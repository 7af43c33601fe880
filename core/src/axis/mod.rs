//! The one grammar of an axis, its one merge and its one resolver.
//!
//! The server's `[[axis]]` tables, `ilc-client axis create --file` and `axis create`'s flags
//! all describe an axis as [`AxisParams`], with these field names, and [`resolve`] turns it
//! into the [`ilc_proto::AxisConfig`] sent on the wire. A file and flags together are one
//! [`Overlay`]: `file.overridden_by(flags)`, field by field, a flag winning.
//!
//! ```toml
//! id = "x"
//! law = "ag-mfiic"            # a preset, or a table of the law grammar (crate::law::grammar)
//! reference = { f1 = 100.0 }  # a chirp; or { values = [...] }; or { csv = "r.csv" }
//! stages = { e3 = [101, 500] }
//! stop = { max_trials = 1000 }
//! limits = { u_min = -2.0, u_max = 2.0, max_slew = 0.2, boundary = "from-rest" }
//! guard = { diverge_factor = 3.0, gain_drop = 10.0 }
//! detector = {}
//! units = "mm"
//! input_units = "V"
//! ```
//!
//! | field | meaning | default |
//! | --- | --- | --- |
//! | `id` | 1–64 ASCII letters, digits, `-`, `_` | required |
//! | `law` | a preset name or a law table; a table with no `preset`, `name` or `family` starts from [`DEFAULT_PRESET`] | [`DEFAULT_PRESET`] |
//! | `reference` | a chirp (`amplitude`, `f0`, `f1`, `n`, `sample_period`, `sweep_end`; `kind = "chirp"` optional), samples (`values`, `sample_period`; `kind = "samples"` optional) or a CSV file (`csv`, `sample_period`; the last column, relative to the file that names it) | the paper's chirp: 1, 0 Hz, 100 Hz, 2000 samples, 1 ms, `trial-end` |
//! | `stages` | `e1`, `e2`, `e3`: the M-RMS stages' 1-based inclusive trial ranges, each optional | 1–20, 21–100, 101–1000 |
//! | `stop` | `max_trials`, `target_rms` (also written at the top level, as server files do) | never stop |
//! | `limits` | `u_min`, `u_max`, `max_slew`, `max_change_rms`, `boundary`, `u_rest` ([`crate::Envelope`]) | none |
//! | `guard` | `diverge_factor`, `abort_rms`, `gain_drop` ([`crate::guard`]) | never hold |
//! | `detector` | `ratio`, `persist`, `warmup`, `smoothing`, `z` ([`crate::law::change`]); `{}` is the default rule | no detection |
//! | `units`, `input_units` | what r, y, e and u are measured in (1–16 printable bytes) | none |
//!
//! The chirp's `f0`, `f1` and `n` may also be written `chirp_f0`, `chirp_f1` and `samples`,
//! the names of `axis create`'s flags. Unknown fields are refused, as is whatever the resolver
//! cannot honour, with an error naming the field. A server's retention of signals is the
//! store's business, not the axis's, so its `[[axis]]` table adds `retention` itself.

mod overlay;
mod params;
mod resolve;

pub use overlay::Overlay;
pub use params::{AxisParams, ReferenceKind, ReferenceParams, StageParams, StopParams};
pub use resolve::{reference_spec, resolve, DEFAULT_PRESET};

//! What a study is, validated and typed: the spec each entry point of the runtime takes
//! (`runtime::{run, sweep, tune}`), built from the command line (or the Python package) once,
//! recorded in manifest.json (`spec`) and read back by a bare `--resume` and by `merge`, so that
//! they run exactly the study that was started, whatever flags exist.
//!
//! A spec holds what the results depend on and how the engine is chosen; how this invocation
//! runs (the output directory, a shard, the progress bar) is the runtime's `Invocation`.

use serde::{Deserialize, Serialize};

use crate::engine::options::EngineFlags;
use crate::setup::config::Config;
use std::collections::BTreeMap;

/// What a spec holds when its caller leaves it out (the command line's defaults and the
/// Python package's).
pub mod defaults {
    /// Arms of a GPU study re-run on the f64 CPU reference (`--verify`).
    pub const VERIFY: u64 = 8;
    /// How an objective combines trials (`--objective-over`).
    pub const OBJECTIVE_OVER: &str = "single";
    /// Candidates of a tune's Latin-hypercube design (`--candidates`).
    pub const CANDIDATES: usize = 64;
    /// Arms every candidate runs in a tune's first round (`--first-arms`).
    pub const FIRST_ARMS: u64 = 4;
    /// A tune's most rounds (`--max-rounds`).
    pub const MAX_ROUNDS: usize = 12;
}

/// How the engine is chosen (`--backend`, `--chunk-arms`, `--adapter`, `--gpu-memory`) and how
/// many arms of a GPU study are re-run on the f64 CPU reference (`--verify`).
/// Recorded as `spec.engine`: the flags' keys (`backend`, `chunk_arms`, `adapter`,
/// `gpu_memory_mib`) beside `verify`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EngineChoice {
    #[serde(flatten)]
    pub flags: EngineFlags,
    pub verify: u64,
}

/// What a ranking minimises, as given (`--objective`, `--objective-trial` from 1,
/// `--objective-over`, `--max-diverged`); checked against the points when the study starts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectiveSpec {
    pub objective: Option<String>,
    pub trial: Option<u32>,
    pub over: String,
    pub max_diverged: Option<f64>,
}

/// The study point a run was taken from (`run --point`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FromPoint {
    pub dir: String,
    pub command: String,
    /// A sweep's point number (from 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point: Option<usize>,
    /// A tune's candidate number (from 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub candidate: Option<usize>,
    /// The rank it was taken at (from 1), when taken by rank.
    pub rank: Option<usize>,
    /// Each axis's value as points.csv or candidates.csv records it.
    pub values: BTreeMap<String, String>,
}

/// `run`: one configuration over its arms.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// The resolved configuration (file or preset, `--set`s, a study point's values).
    pub config: Config,
    /// Adds each arm's plant to the rows (`--rows-plant`).
    pub rows_plant: bool,
    /// Work units (arms) per committed chunk.
    pub chunk: u64,
    pub engine: EngineChoice,
    /// The study point the configuration was taken from (`run --point`).
    pub from_point: Option<FromPoint>,
}

/// `sweep`: a grid of configurations over the same sampled arms.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepSpec {
    /// The base configuration (its `[sweep.grid]` included).
    pub config: Config,
    /// The `--grid KEY=VALUES` axes, as given (after `[sweep.grid]`'s).
    pub grid: Vec<String>,
    pub arms_per_point: Option<u64>,
    pub objective: ObjectiveSpec,
    /// The summary heatmap.svg draws, as an objective (`--heatmap`).
    pub heatmap: Option<String>,
    /// `--heatmap-axes X,Y`.
    pub heatmap_axes: Option<String>,
    pub rows_plant: bool,
    pub chunk: u64,
    pub engine: EngineChoice,
}

/// `tune`: racing over a space (`--space`) or a grid (`--grid`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TuneSpec {
    pub config: Config,
    pub space: Vec<String>,
    pub grid: Vec<String>,
    pub candidates: usize,
    pub design_seed: Option<u64>,
    pub first_arms: u64,
    pub budget: Option<u64>,
    pub max_rounds: usize,
    pub objective: ObjectiveSpec,
    pub chunk: u64,
    pub engine: EngineChoice,
}

/// Any study's spec, as manifest.json records it (`"kind": "run" | "sweep" | "tune"`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum StudySpec {
    Run(RunSpec),
    Sweep(SweepSpec),
    Tune(TuneSpec),
}

impl StudySpec {
    /// The command that runs it.
    pub fn command(&self) -> &'static str {
        match self {
            StudySpec::Run(_) => "run",
            StudySpec::Sweep(_) => "sweep",
            StudySpec::Tune(_) => "tune",
        }
    }
}

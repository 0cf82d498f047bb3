//! Engines: what runs a batch of arm jobs and returns every trial's outcome. The [`Engine`]
//! trait and [`EngineKind`], where an engine ran its arms; the engine settings
//! ([`options::EngineOptions`], with the [`Backend`](options::Backend) a user chooses), resolved
//! once from flags, `[engine]` and the environment; the engine's selection ([`backend`]); the f64 CPU reference
//! ([`cpu::CpuEngine`], scalar) and its lane-parallel twin ([`lanes::LaneEngine`]), the GPU engine that mirrors it in WGSL ([`gpu::GpuEngine`]), the
//! tolerances between the two ([`compare`]) and the progress bar engines advance ([`progress`]).
//!
//! May use: `physics`, `setup`. Knows nothing of studies, statistics, files or the command line.

pub mod backend;
pub mod compare;
pub mod cpu;
pub mod gpu;
pub mod lanes;
pub mod learn;
pub mod notes;
pub mod options;
pub mod progress;

use crate::engine::progress::Progress;
use crate::physics::rollout::{SimParams, TrialOutcome};
use crate::setup::plan::ArmJob;

/// Arms per batch an engine asks for by default ([`Engine::preferred_chunk`]): the CPU
/// engine's (host memory grows with it) and a CPU adapter's.
pub const DEFAULT_BATCH_ARMS: u64 = 16_384;

/// The outcomes of one arm, one per trial.
pub type ArmOutcomes = Vec<TrialOutcome>;

/// What one arm produced: its initial states and its outcome in every trial.
#[derive(Clone, Debug)]
pub struct ArmRecord {
    /// The arm's index in the run (its sample index).
    pub arm: u64,
    /// `x_j(0)` of every trial.
    pub x0: Vec<nalgebra::Vector4<f64>>,
    pub outcomes: ArmOutcomes,
}

/// Where an engine ran its arms, as manifest.json's `backend` records it: `"cpu"`, `"gpu"`, or
/// `"gpu+cpu"` after a GPU failure under `--backend auto` (the rest on the f64 CPU engine).
/// Not the user's choice ([`options::Backend`]): `auto` becomes `gpu` or `cpu`.
///
/// [`name`](EngineKind::name) is the one table of its strings: serde and [`FromStr`](std::str::FromStr)
/// (reading a manifest) go through it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EngineKind {
    /// An f64 CPU engine (lanes or scalar).
    Cpu,
    /// The GPU engine.
    Gpu,
    /// The GPU engine, then the f64 CPU engine for the arms after a GPU failure.
    GpuThenCpu,
}

impl EngineKind {
    pub const ALL: [EngineKind; 3] = [EngineKind::Cpu, EngineKind::Gpu, EngineKind::GpuThenCpu];

    /// The name manifest.json records.
    pub fn name(self) -> &'static str {
        match self {
            EngineKind::Cpu => "cpu",
            EngineKind::Gpu => "gpu",
            EngineKind::GpuThenCpu => "gpu+cpu",
        }
    }

    /// Whether any arm ran on the GPU (so results are f32 and verified against the f64 engine).
    pub fn is_gpu(self) -> bool {
        self != EngineKind::Cpu
    }

    /// The kind a manifest's `backend` value names, if it names one.
    pub fn of_json(v: &serde_json::Value) -> Option<EngineKind> {
        v.as_str()?.parse().ok()
    }
}

impl std::str::FromStr for EngineKind {
    type Err = String;
    fn from_str(s: &str) -> Result<EngineKind, String> {
        EngineKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("backend {s:?}: expected cpu, gpu or gpu+cpu"))
    }
}

impl std::fmt::Display for EngineKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

impl serde::Serialize for EngineKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for EngineKind {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<EngineKind, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// Something that runs arm jobs.
pub trait Engine {
    /// Where the arms ran so far.
    fn backend(&self) -> EngineKind;
    /// A human-readable description (adapter name, precision, threads).
    fn describe(&self) -> String;
    /// Runs every trial of every job; the result is in the order of `jobs`. Results must not
    /// depend on how the caller splits jobs into batches.
    fn run_batch(
        &mut self,
        sim: &SimParams,
        jobs: &[ArmJob],
        progress: &Progress,
    ) -> anyhow::Result<Vec<ArmOutcomes>>;
    /// The adapter the engine runs on (name, backend, limits), for manifest.json.
    fn adapter_info(&self) -> Option<serde_json::Value> {
        None
    }
    /// A note on how the run went that the manifest should record (e.g. a fallback to the CPU).
    fn note(&self) -> Option<String> {
        None
    }
    /// Arms per `run_batch` call that keep this engine busy: the GPU engine's arms in flight
    /// (262,144 on a discrete GPU), [`DEFAULT_BATCH_ARMS`] otherwise. Results do not depend on
    /// it.
    fn preferred_chunk(&self) -> u64 {
        DEFAULT_BATCH_ARMS
    }
    /// The arms (sample-index ranges `[first, end)`) that ran on the CPU engine although the
    /// engine is a GPU one: after a GPU failure under `--backend auto`. Empty otherwise.
    fn arms_on_cpu(&self) -> Vec<(u64, u64)> {
        Vec::new()
    }
    /// The bytes of the GPU buffers the engine holds (after a batch: every chunk of the arms in
    /// flight, the readback and the uniforms; `ilcsweep bench`); `None` for an engine that holds
    /// none.
    fn gpu_buffer_bytes(&self) -> Option<u64> {
        None
    }
    /// Why this engine, asked for by name, would refuse trials of `steps` control steps at its
    /// first batch (a limit of the engine or its adapter, or a chunk size that does not fit),
    /// so that the command refuses before any work; `None` when it runs them (an engine that
    /// falls back to the CPU runs every horizon).
    fn refuses(&self, _steps: u32) -> Option<String> {
        None
    }
}

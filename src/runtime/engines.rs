//! The engine a study runs on: the spec's choice resolved with the `[engine]` keys and the
//! invocation's environment ([`EngineOptions::resolve`]), or the one a merge finishes with,
//! recorded by the shards, which runs no arm.

use crate::engine::options::EngineOptions;
use crate::engine::{Engine, EngineKind};
use crate::runtime::Invocation;
use crate::setup::config::Config;
use crate::study::spec::EngineChoice;

/// The engine a merge finishes with: the shards' recorded backend and description. It runs no
/// arms (every chunk is committed); verify re-runs its sample on the f64 CPU engine as usual.
pub struct RecordedEngine {
    backend: EngineKind,
    describe: String,
}

impl RecordedEngine {
    /// `gpu` as `gpu`; anything else (`gpu+cpu` included) as `cpu`.
    pub fn new(backend: EngineKind, describe: &str) -> RecordedEngine {
        RecordedEngine {
            backend: match backend {
                EngineKind::Gpu => EngineKind::Gpu,
                EngineKind::Cpu | EngineKind::GpuThenCpu => EngineKind::Cpu,
            },
            describe: describe.to_string(),
        }
    }
}

impl Engine for RecordedEngine {
    fn backend(&self) -> EngineKind {
        self.backend
    }
    fn describe(&self) -> String {
        self.describe.clone()
    }
    fn run_batch(
        &mut self,
        _: &crate::physics::rollout::SimParams,
        _: &[crate::setup::plan::ArmJob],
        _: &crate::engine::progress::Progress,
    ) -> anyhow::Result<Vec<crate::engine::ArmOutcomes>> {
        anyhow::bail!("merge: a chunk is missing from the shards (no arm is run in a merge)")
    }
}

/// The engine settings of `choice`: its flags, else the `[engine]` keys of `config`, else the
/// invocation's environment variables (docs/gpu.md).
pub fn options(
    choice: &EngineChoice,
    config: &Config,
    inv: &Invocation,
) -> anyhow::Result<EngineOptions> {
    let env = |k: &str| inv.env.get(k).cloned();
    Ok(EngineOptions::resolve(
        &choice.flags,
        Some(&config.engine),
        &env,
    )?)
}

/// The engine for a study: the recorded one (backend, description) for a merge, else the
/// choice's, with a note to print when `auto` fell back to the CPU.
pub fn engine_for(
    choice: &EngineChoice,
    config: &Config,
    inv: &Invocation,
) -> anyhow::Result<(Box<dyn Engine>, Option<String>)> {
    if let Some((b, d)) = &inv.recorded_engine {
        return Ok((Box::new(RecordedEngine::new(*b, d)), None));
    }
    crate::engine::backend::select(&options(choice, config, inv)?)
}

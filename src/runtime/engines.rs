//! The engine a study runs on: `--backend`'s (with the `[engine]` keys where no flag overrides
//! them), or the one a merge finishes with, recorded by the shards, which runs no arm.

use crate::engine::Engine;
use crate::setup::config::Config;
use crate::study::spec::EngineChoice;

/// The engine a merge finishes with: the shards' recorded backend and description. It runs no
/// arms (every chunk is committed); verify re-runs its sample on the f64 CPU engine as usual.
pub struct RecordedEngine {
    backend: &'static str,
    describe: String,
}

impl RecordedEngine {
    pub fn new(backend: &str, describe: &str) -> RecordedEngine {
        RecordedEngine {
            backend: if backend == "gpu" { "gpu" } else { "cpu" },
            describe: describe.to_string(),
        }
    }
}

impl crate::engine::Engine for RecordedEngine {
    fn backend(&self) -> &'static str {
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

/// The engine for a study: the recorded one (backend, description) for a merge, else the
/// choice's, with a note to print when `auto` fell back to the CPU.
pub fn engine_for(
    choice: &EngineChoice,
    config: &Config,
    recorded: Option<&(String, String)>,
) -> anyhow::Result<(Box<dyn Engine>, Option<String>)> {
    if let Some((b, d)) = recorded {
        return Ok((Box::new(RecordedEngine::new(b, d)), None));
    }
    let mib = choice.gpu_memory_mib.or(config.engine.gpu_memory_mib);
    let gpu = crate::engine::gpu::GpuOptions {
        chunk_arms: choice.chunk_arms,
        adapter: choice.adapter,
        memory_budget: mib.map(|m| m.saturating_mul(1 << 20)),
        fallback: false,
    };
    crate::engine::backend::select(choice.backend, &gpu)
}

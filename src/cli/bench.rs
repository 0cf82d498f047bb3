//! `ilcsweep bench`: the standard workload timed on every engine in the same invocation, so
//! that ratios between engines are measured side by side (docs/performance.md).
//!
//! The workload is the paper preset with `--arms` arms (16,384), T = 10 s at 1 ms and
//! `--trials` trials (3); `--set` changes any key. Each engine first runs one warm-up trial of
//! the whole workload (every arm), which is not timed: it compiles the GPU's shaders and
//! pipelines, allocates the GPU engine's buffers for every arm (which the timed batch then
//! reuses; on a CPU adapter this is also where the host faults their pages in) and starts the
//! threads. Then all trials of all arms are timed as one batch, the arms' jobs (initial states,
//! rectifying vectors) prepared beforehand; the timed batch still zeroes the stored command
//! before its first trial, as every batch does. Peak host memory is the
//! process's VmHWM, reset before each engine through /proc/self/clear_refs.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use serde_json::json;

use crate::engine::options::{Backend, EngineFlags};
use crate::engine::progress::Progress;
use crate::engine::{cpu, gpu, lanes, Engine};
use crate::setup::plan::{ArmJob, Plan};
use crate::setup::table;

/// The engines `--engines` names.
const ENGINES: [Backend; 3] = [Backend::Gpu, Backend::Cpu, Backend::CpuScalar];

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Number of arms.
    #[arg(long, default_value_t = 16_384)]
    pub arms: u64,
    /// Timed trials per arm (after the warm-up trial).
    #[arg(long, default_value_t = 3)]
    pub trials: u32,
    /// Sets one key of the paper preset, e.g. --set sim.t_end=1 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// The engines to time, in order (an unavailable GPU is reported and skipped).
    #[arg(long, value_delimiter = ',', default_value = "gpu,cpu,cpu-scalar")]
    pub engines: Vec<String>,
    /// Also writes the figures as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// One engine's figures.
#[derive(serde::Serialize, Debug, Clone)]
pub struct EngineFigures {
    /// `gpu`, `cpu` or `cpu-scalar`.
    pub engine: Backend,
    /// The engine's `describe()`: adapter, instruction set, threads.
    pub device: String,
    /// Arms × trials × control steps over the timed seconds.
    pub arm_steps_per_s: f64,
    /// Timed seconds over trials.
    pub seconds_per_trial: f64,
    /// Peak resident host memory while the engine ran (VmHWM), bytes; `None` if unreadable.
    pub peak_host_bytes: Option<u64>,
    /// Bytes of the GPU buffers the engine holds after the timed batch (every chunk of the arms
    /// in flight, the readback, the uniforms); `None` for a CPU engine.
    pub gpu_buffer_bytes: Option<u64>,
}

pub fn cmd_bench(a: &BenchArgs) -> anyhow::Result<()> {
    if a.arms == 0 {
        crate::usage!("--arms 0: must be at least 1");
    }
    if a.trials == 0 {
        crate::usage!("--trials 0: must be at least 1");
    }
    let mut engines = Vec::new();
    for e in &a.engines {
        match <Backend as clap::ValueEnum>::from_str(e, false) {
            Ok(b) if ENGINES.contains(&b) => engines.push(b),
            _ => crate::usage!("--engines {e}: expected a list of gpu, cpu, cpu-scalar"),
        }
    }
    let plan = plan(a, a.arms, a.trials)?;
    let warm = plan_warmup(a)?;
    let (t_end, s) = (plan.sim.steps as f64 * plan.sim.dt, plan.sim.steps);
    println!(
        "workload: paper preset, {} arms, T = {t_end} s at {} ms ({s} steps), {} timed trials, {} threads",
        plan.arms,
        plan.sim.dt * 1e3,
        plan.trials,
        rayon::current_num_threads()
    );
    let jobs: Vec<ArmJob> = (0..plan.arms).map(|i| plan.job(i)).collect();
    let wjobs: Vec<ArmJob> = (0..warm.arms).map(|i| warm.job(i)).collect();
    let mut figs = Vec::new();
    for &name in &engines {
        let Some(mut eng) = open(name) else { continue };
        reset_peak();
        eng.run_batch(&warm.sim, &wjobs, &Progress::hidden())?;
        let t0 = Instant::now();
        eng.run_batch(&plan.sim, &jobs, &Progress::hidden())?;
        let secs = t0.elapsed().as_secs_f64();
        let steps = plan.arms as f64 * plan.trials as f64 * s as f64;
        figs.push(EngineFigures {
            engine: name,
            device: eng.describe(),
            arm_steps_per_s: steps / secs,
            seconds_per_trial: secs / plan.trials as f64,
            peak_host_bytes: peak_host_bytes(),
            gpu_buffer_bytes: eng.gpu_buffer_bytes(),
        });
        print_row(figs.last().expect("just pushed"));
    }
    print_ratios(&figs);
    if let Some(path) = &a.json {
        let doc = json!({
            "workload": {
                "preset": "paper",
                "arms": plan.arms,
                "trials": plan.trials,
                "steps": s,
                "dt": plan.sim.dt,
                "t_end": t_end,
                "substeps": plan.sim.substeps,
                "sets": a.sets,
                "threads": rayon::current_num_threads(),
                "warmup": format!("one trial on all {} arms, not timed (shader compilation, buffer allocation)", warm.arms),
            },
            "engines": figs,
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc)? + "\n")
            .map_err(|e| anyhow::anyhow!("--json {}: {e}", path.display()))?;
    }
    Ok(())
}

/// The paper preset with the bench's sizes and `--set` overrides.
fn plan(a: &BenchArgs, arms: u64, trials: u32) -> anyhow::Result<Plan> {
    let mut sets = vec!["sim.t_end=10".to_string(), "sim.dt=0.001".to_string()];
    sets.extend(a.sets.iter().cloned());
    sets.push(format!("sim.arms={arms}"));
    sets.push(format!("sim.trials={trials}"));
    let (cfg, _) = table::load(None, "paper", &sets)?;
    Ok(Plan::new(cfg)?)
}

/// The warm-up: one trial of the same workload, every arm (so that the GPU engine's buffers
/// are allocated before the timed batch, which then reuses them).
fn plan_warmup(a: &BenchArgs) -> anyhow::Result<Plan> {
    plan(a, a.arms, 1)
}

/// The engine `name`, or `None` (with a line on stderr) when it cannot run here. The GPU
/// engine's settings come from the environment (docs/gpu.md), as for every command.
fn open(name: Backend) -> Option<Box<dyn Engine>> {
    match name {
        Backend::Gpu | Backend::Auto => {
            let flags = EngineFlags {
                backend: Backend::Gpu,
                ..EngineFlags::default()
            };
            let opened = crate::cli::args::engine_options(&flags, None)
                .and_then(|o| Ok(gpu::GpuEngine::with_options(&o)?));
            match opened {
                Ok(g) => Some(Box::new(g)),
                Err(e) => {
                    eprintln!("bench: gpu skipped: {e}");
                    None
                }
            }
        }
        Backend::Cpu => Some(Box::new(lanes::LaneEngine::default())),
        Backend::CpuScalar => Some(Box::new(cpu::CpuEngine::default())),
    }
}

fn print_row(f: &EngineFigures) {
    let mib =
        |b: Option<u64>| b.map_or("-".to_string(), |b| format!("{:.1}", b as f64 / 1048576.0));
    println!(
        "{:<10} {:>10.3e} arm-steps/s  {:>9.4} s/trial  peak host {:>8} MiB  GPU buffers {:>8} MiB  {}",
        f.engine,
        f.arm_steps_per_s,
        f.seconds_per_trial,
        mib(f.peak_host_bytes),
        mib(f.gpu_buffer_bytes),
        f.device
    );
}

/// Each engine's throughput over `cpu-scalar`'s, when both ran.
fn print_ratios(figs: &[EngineFigures]) {
    let Some(base) = figs.iter().find(|f| f.engine == Backend::CpuScalar) else {
        return;
    };
    for f in figs.iter().filter(|f| f.engine != Backend::CpuScalar) {
        println!(
            "{} / cpu-scalar: {:.2}x (same invocation)",
            f.engine,
            f.arm_steps_per_s / base.arm_steps_per_s
        );
    }
}

/// Resets the process's peak resident set (VmHWM), so that each engine's peak is its own.
fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// VmHWM of /proc/self/status, bytes (the one reader, in `cli::study`).
fn peak_host_bytes() -> Option<u64> {
    crate::runtime::checks::peak_rss_bytes()
}

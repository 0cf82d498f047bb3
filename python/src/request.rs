//! A request of the Python package (JSON) → the typed spec and the invocation the command line
//! would make of the same arguments → the study runtime → the outcome (JSON). The package turns
//! its keyword arguments into `sets` exactly as the command line turns `--trials`, `--seed`,
//! `--arms` and `--rows` into `--set`s, so that the same study gives the same bytes.

use std::path::PathBuf;
use std::sync::Arc;

use ilcsweep::engine::options::EngineFlags;
use ilcsweep::engine::progress::Watch;
use ilcsweep::runtime::error::{kind, Kind};
use ilcsweep::runtime::merge_study::{self, Finished, MergeOutcome};
use ilcsweep::runtime::run_study::{self, RunOutcome};
use ilcsweep::runtime::signals::StopFlag;
use ilcsweep::runtime::sweep_study::{self, SweepOutcome};
use ilcsweep::runtime::tune_study::{self, TuneOutcome};
use ilcsweep::runtime::{recorded_spec, shard, Invocation};
use ilcsweep::setup::config::{Config, ConfigError};
use ilcsweep::study::chunks::DEFAULT_CHUNK_UNITS;
use ilcsweep::study::manifest::Manifest;
use ilcsweep::study::spec::{
    defaults, EngineChoice, ObjectiveSpec, RunSpec, StudySpec, SweepSpec, TuneSpec,
};
use serde::Deserialize;
use serde_json::{json, Value};

/// What the package asks for; every field the package leaves out takes the command line's
/// default.
#[derive(Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
struct Request {
    command: String,
    out: Option<PathBuf>,
    /// A TOML file (`CONFIG`), the preset (`--preset`) and the `--set`s, in order.
    config: Option<PathBuf>,
    preset: Option<String>,
    sets: Vec<String>,
    force: bool,
    shard: Option<String>,
    rows_plant: bool,
    chunk: Option<u64>,
    engine: EngineFlags,
    verify: Option<u64>,
    objective: Option<String>,
    objective_trial: Option<u32>,
    objective_over: Option<String>,
    max_diverged: Option<f64>,
    grid: Vec<String>,
    arms_per_point: Option<u64>,
    heatmap: Option<String>,
    heatmap_axes: Option<String>,
    space: Vec<String>,
    candidates: Option<usize>,
    design_seed: Option<u64>,
    first_arms: Option<u64>,
    budget: Option<u64>,
    max_rounds: Option<usize>,
    dirs: Vec<PathBuf>,
    partial: bool,
    /// The call as the package renders it (manifest.json `argv`).
    argv: Vec<String>,
    /// `trace`: initial states, or a study to replay an arm of.
    x0: Vec<[f64; 4]>,
    from: Option<PathBuf>,
    arm: Option<u64>,
    point: Option<u64>,
}

fn parse(text: &str) -> anyhow::Result<Request> {
    serde_json::from_str(text).map_err(|e| ConfigError::Usage(format!("{e}")).into())
}

impl Request {
    fn out(&self) -> anyhow::Result<PathBuf> {
        self.out
            .clone()
            .ok_or_else(|| ConfigError::Usage("out: no output directory given".into()).into())
    }

    /// The configuration: the file or preset with the `sets` in order.
    fn config(&self) -> anyhow::Result<Config> {
        let preset = self.preset.as_deref().unwrap_or("paper");
        let (cfg, _) = ilcsweep::setup::table::load(self.config.as_deref(), preset, &self.sets)?;
        Ok(cfg)
    }

    fn chunk(&self) -> anyhow::Result<u64> {
        match self.chunk {
            Some(0) => Err(ConfigError::Usage("chunk=0: must be at least 1".into()).into()),
            Some(n) => Ok(n),
            None => Ok(DEFAULT_CHUNK_UNITS),
        }
    }

    fn engine(&self) -> EngineChoice {
        EngineChoice {
            flags: self.engine.clone(),
            verify: self.verify.unwrap_or(defaults::VERIFY),
        }
    }

    fn objective(&self) -> ObjectiveSpec {
        ObjectiveSpec {
            objective: self.objective.clone(),
            trial: self.objective_trial,
            over: (self.objective_over.as_deref())
                .unwrap_or(defaults::OBJECTIVE_OVER)
                .to_string(),
            max_diverged: self.max_diverged,
        }
    }

    /// The invocation into `out`: never printing, stopped by `stop`, watched by `watch`, with
    /// the process's environment (the engine's variables, docs/gpu.md).
    fn invocation(&self, stop: StopFlag, watch: Arc<Watch>) -> anyhow::Result<Invocation> {
        let shard = shard::resolve(self.shard.as_deref(), None, &|_| None)?;
        Ok(Invocation {
            force: self.force,
            shard,
            stop,
            watch: Some(watch),
            argv: self.argv.clone(),
            env: std::env::vars().collect(),
            ..Invocation::new(&self.out()?)
        })
    }

    fn spec(&self) -> anyhow::Result<StudySpec> {
        Ok(match self.command.as_str() {
            "run" => StudySpec::Run(RunSpec {
                config: self.config()?,
                rows_plant: self.rows_plant,
                chunk: self.chunk()?,
                engine: self.engine(),
                from_point: None,
            }),
            "sweep" => StudySpec::Sweep(SweepSpec {
                config: self.config()?,
                grid: self.grid.clone(),
                arms_per_point: self.arms_per_point,
                objective: self.objective(),
                heatmap: self.heatmap.clone(),
                heatmap_axes: self.heatmap_axes.clone(),
                rows_plant: self.rows_plant,
                chunk: self.chunk()?,
                engine: self.engine(),
            }),
            "tune" => StudySpec::Tune(TuneSpec {
                config: self.config()?,
                space: self.space.clone(),
                grid: self.grid.clone(),
                candidates: self.candidates.unwrap_or(defaults::CANDIDATES),
                design_seed: self.design_seed,
                first_arms: self.first_arms.unwrap_or(defaults::FIRST_ARMS),
                budget: self.budget,
                max_rounds: self.max_rounds.unwrap_or(defaults::MAX_ROUNDS),
                objective: self.objective(),
                chunk: self.chunk()?,
                engine: self.engine(),
            }),
            other => ilcsweep::usage!("{other}: not a study (run, sweep, tune, merge, resume)"),
        })
    }
}

/// Runs the study of `text` (a request) to its end, or until `stop` is set.
pub fn execute(text: &str, stop: StopFlag, watch: Arc<Watch>) -> anyhow::Result<Value> {
    let req = parse(text)?;
    let mut inv = req.invocation(stop, watch)?;
    match req.command.as_str() {
        "merge" => merged(merge_study::merge(&req.dirs, &inv, req.partial)?, &inv),
        "resume" => {
            let what = format!("resume({})", inv.out.display());
            let m = Manifest::read(&inv.out, &what, "not the out of a study")?;
            inv.resume = true;
            ran(recorded_spec(&inv.out, &m.command)?, &inv)
        }
        _ => ran(req.spec()?, &inv),
    }
}

/// Runs `spec` into `inv.out`.
fn ran(spec: StudySpec, inv: &Invocation) -> anyhow::Result<Value> {
    match spec {
        StudySpec::Run(s) => Ok(run_json(run_study::run(&s, inv)?, inv)),
        StudySpec::Sweep(s) => Ok(sweep_json(sweep_study::sweep(&s, inv)?, inv)),
        StudySpec::Tune(s) => {
            let o = tune_study::tune(&s, inv)?;
            let text = o.stop_text(&inv.out);
            let complete = matches!(o, TuneOutcome::Done(_));
            Ok(json!({"command": "tune", "path": inv.out, "complete": complete, "text": text}))
        }
    }
}

fn run_json(o: RunOutcome, inv: &Invocation) -> Value {
    match o {
        RunOutcome::Done(d) => json!({
            "command": "run", "path": d.out, "complete": true,
            "engine": d.engine, "engine_seconds": d.engine_seconds, "arm_steps": d.arm_steps,
            "files": d.files,
        }),
        RunOutcome::Shard(s) => {
            json!({"command": "run", "path": inv.out, "complete": false, "text": s.to_string()})
        }
    }
}

fn sweep_json(o: SweepOutcome, inv: &Invocation) -> Value {
    match o {
        SweepOutcome::Done(d) => json!({
            "command": "sweep", "path": d.out, "complete": true,
            "engine": d.engine, "engine_seconds": d.engine_seconds,
        }),
        SweepOutcome::Shard(s) => {
            json!({"command": "sweep", "path": inv.out, "complete": false, "text": s.to_string()})
        }
        SweepOutcome::DryRun(d) => json!({
            "command": "sweep", "path": inv.out, "complete": false,
            "text": format!("{} points × {} arms per point × {} trials: {:.3e} arm-steps; nothing ran", d.points, d.arms, d.trials, d.arm_steps as f64),
        }),
    }
}

fn merged(o: MergeOutcome, inv: &Invocation) -> anyhow::Result<Value> {
    Ok(match o {
        MergeOutcome::Partial {
            pieces,
            held,
            total,
        } => json!({
            "command": "merge", "path": inv.out, "complete": false,
            "text": format!("partial merge of {pieces} pieces: {held} of {total} chunks in {}; merge it with the rest later", inv.out.display()),
        }),
        MergeOutcome::Whole(Finished::Run(o)) => run_json(o, inv),
        MergeOutcome::Whole(Finished::Sweep(o)) => sweep_json(o, inv),
    })
}

/// A short call that is not a study: `validate`, `devices`, `trace`.
pub fn call(text: &str) -> anyhow::Result<Value> {
    let req = parse(text)?;
    match req.command.as_str() {
        "validate" => validate(&req),
        "devices" => devices(),
        "trace" => trace(&req),
        other => ilcsweep::usage!("{other}: not a call (validate, devices, trace)"),
    }
}

/// What `ilcsweep validate` prints, as values.
fn validate(req: &Request) -> anyhow::Result<Value> {
    let plan = ilcsweep::setup::plan::Plan::new(req.config()?)?;
    let s = &plan.stability;
    let areas: Vec<Value> = (plan.pulse_areas().into_iter())
        .map(|(trial, window, area)| json!({"trial": trial, "window_s": window, "area": area}))
        .collect();
    Ok(json!({
        "config": serde_json::to_value(&plan.config)?,
        "arms": plan.arms,
        "trials": plan.trials,
        "steps": plan.sim.steps,
        "tail_start": plan.sim.tail_start,
        "arm_steps": plan.arms * plan.trials as u64 * plan.sim.steps as u64,
        "stability": {
            "lambda_per_s": s.lambda, "plant_step_s": s.plant_step, "lambda_h": s.lambda_h,
            "rk4_bound": ilcsweep::setup::stability::RK4_REAL_BOUND,
            "min_substeps": s.min_substeps, "sampled_gain": s.sampled_gain,
        },
        "rho": {"eq16": plan.rho.eq16, "u_model": plan.rho.u_model},
        "pulse_areas": areas,
        "mismatch": plan.config.plant.mismatch.describe(),
        "warnings": plan.warnings,
    }))
}

/// The adapters `ilcsweep devices` lists, numbered as `--adapter N` takes them, and the one
/// the GPU engine would use.
fn devices() -> anyhow::Result<Value> {
    let inst = ilcsweep::engine::gpu::instance();
    let list: Vec<Value> = (ilcsweep::engine::gpu::adapters(&inst).iter().enumerate())
        .map(|(n, a)| {
            let i = a.get_info();
            let l = a.limits();
            json!({
                "index": n, "name": i.name, "backend": format!("{:?}", i.backend),
                "type": format!("{:?}", i.device_type), "vendor": i.vendor, "device": i.device,
                "driver": i.driver, "driver_info": i.driver_info,
                "max_storage_binding_mib": l.max_storage_buffer_binding_size >> 20,
                "max_buffer_mib": l.max_buffer_size >> 20,
            })
        })
        .collect();
    let flags = EngineFlags {
        backend: ilcsweep::engine::options::Backend::Gpu,
        ..EngineFlags::default()
    };
    let env = |k: &str| std::env::var(k).ok();
    let opts = ilcsweep::engine::options::EngineOptions::resolve(&flags, None, &env)?;
    let chosen = ilcsweep::engine::gpu::choose_adapter(&inst, &opts.adapter)
        .ok()
        .map(|(n, _)| n);
    Ok(json!({"adapters": list, "chosen": chosen}))
}

/// `ilcsweep trace`: given states (`x0`) or a replay (`from`, `arm`, `point`) into `out`.
fn trace(req: &Request) -> anyhow::Result<Value> {
    use ilcsweep::runtime::trace_arm;
    let subject = match &req.from {
        Some(dir) => {
            let Some(arm) = req.arm else {
                ilcsweep::usage!("arm: replaying a study needs the arm (as in its trials.csv)")
            };
            trace_arm::from_dir(dir, arm, req.point)?
        }
        None => {
            if req.x0.is_empty() {
                ilcsweep::usage!("x0: give the initial state [q1, q2, qd1, qd2] (once, or once per trial), or a study to replay an arm of")
            }
            let mut sets = req.sets.clone();
            sets.push("sim.arms=1".into());
            let preset = req.preset.as_deref().unwrap_or("paper");
            let (cfg, _) = ilcsweep::setup::table::load(req.config.as_deref(), preset, &sets)?;
            let states = req.x0.iter().map(|x| nalgebra_state(*x)).collect();
            trace_arm::from_x0(ilcsweep::setup::plan::Plan::new(cfg)?, states)?
        }
    };
    let d = trace_arm::trace(subject, &req.out()?, req.argv.clone())?;
    Ok(
        json!({"path": d.out, "agreement": d.agreement.map(|a| json!({
            "values": a.values, "max_abs_deviation": a.max_abs_deviation,
            "diverged_mismatch": a.diverged_mismatch,
        }))}),
    )
}

fn nalgebra_state(x: [f64; 4]) -> nalgebra::Vector4<f64> {
    nalgebra::Vector4::new(x[0], x[1], x[2], x[3])
}

/// `{"ok": value}`, or `{"error": {"kind", "message"}}` with the command line's message (its
/// `error: ` aside) and the kind that gives its exit code.
pub fn outcome_json(r: anyhow::Result<Value>) -> String {
    let v = match r {
        Ok(v) => json!({ "ok": v }),
        Err(e) => {
            let k = match kind(&e) {
                Kind::Usage => "usage",
                Kind::Runtime => "runtime",
                Kind::Interrupted => "interrupted",
            };
            json!({"error": {"kind": k, "message": format!("{e:#}")}})
        }
    };
    v.to_string()
}

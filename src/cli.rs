//! The command line: raw arguments become a validated [`Plan`] before any work starts, and
//! every error is one line naming the flag or key and the bad value.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context};
use clap::{Args, Parser, Subcommand, ValueEnum};
use nalgebra::Vector4;
use serde_json::json;

use crate::config;
use crate::engine::{self, Engine};
use crate::output;
use crate::plan::Plan;
use crate::progress::Progress;
use crate::runner;
use crate::trace;

#[derive(Parser, Debug)]
#[command(
    name = "ilcsweep",
    version,
    about = "Monte Carlo studies of U-model iterative learning control of a 2-DOF arm"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// Where the configuration comes from.
#[derive(Args, Debug, Clone)]
pub struct ConfigArgs {
    /// A TOML configuration file (keys in docs/config.md); unset keys take the preset's values.
    pub config: Option<PathBuf>,
    /// The base configuration.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Sets one key, e.g. --set law.rectify=fixed (repeatable; applied in order, after the file).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Number of trials K (sets sim.trials).
    #[arg(long)]
    pub trials: Option<u32>,
    /// Seed of every random draw (sets sim.seed).
    #[arg(long)]
    pub seed: Option<u64>,
}

impl ConfigArgs {
    /// The validated plan, with `extra` overrides (e.g. sim.arms) applied last.
    /// The `--set` overrides followed by those of `--trials` and `--seed`.
    pub fn overrides(&self) -> Vec<String> {
        let mut sets = self.sets.clone();
        if let Some(k) = self.trials {
            sets.push(format!("sim.trials={k}"));
        }
        if let Some(s) = self.seed {
            sets.push(format!("sim.seed={s}"));
        }
        sets
    }

    pub fn plan(&self, extra: &[String]) -> anyhow::Result<Plan> {
        let mut sets = self.overrides();
        sets.extend_from_slice(extra);
        let (cfg, _) = config::load(self.config.as_deref(), &self.preset, &sets)?;
        Ok(Plan::new(cfg)?)
    }
}

/// Which engine runs the arms.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// The GPU when an adapter is found, otherwise the CPU engine.
    Auto,
    /// The GPU engine (wgpu); an error if no adapter is found.
    Gpu,
    /// The f64 CPU reference engine.
    Cpu,
}

/// Options of the engine.
#[derive(Args, Debug, Clone)]
pub struct EngineArgs {
    /// Engine to run on.
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: Backend,
    /// Arms per GPU chunk (default: as many as the adapter's limits allow).
    #[arg(long, value_name = "N")]
    pub chunk_arms: Option<u64>,
    /// Arms of a GPU run re-run on the f64 CPU engine to check it (0 to skip).
    #[arg(long, value_name = "N", default_value_t = 8)]
    pub verify: u64,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// A Monte Carlo run: every arm with its own random initial states.
    Run {
        #[command(flatten)]
        cfg: ConfigArgs,
        /// Number of arms (sets sim.arms).
        #[arg(long)]
        arms: Option<u64>,
        #[command(flatten)]
        engine: EngineArgs,
        /// Output directory.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
    },
    /// One arm, every control step: trace.csv.
    Trace {
        #[command(flatten)]
        cfg: ConfigArgs,
        /// Initial state q1,q2,qd1,qd2 (rad, rad/s): once for every trial, or once per trial
        /// (+1 after the last with law.reference = next).
        #[arg(long, value_name = "Q1,Q2,QD1,QD2", required = true)]
        x0: Vec<String>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
    },
    /// A grid sweep: every grid point a Monte Carlo run over the same sampled arms (docs/sweep.md).
    Sweep(SweepArgs),
    /// Checks a configuration and prints it resolved, with the stability check and ρ of eq. 16.
    Validate {
        #[command(flatten)]
        cfg: ConfigArgs,
    },
    /// Reproduces the paper's experiments under every reading of its law: results/paper/.
    Reproduce {
        /// Output directory.
        #[arg(long, default_value = "results/paper")]
        out: PathBuf,
        /// Arms per case.
        #[arg(long, default_value_t = 1024)]
        arms: u64,
        /// Seed of every random draw (the same initial states in every case).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Only the paper's literal reading (law current, reference next, kept), not all twelve.
        #[arg(long)]
        literal_only: bool,
        #[command(flatten)]
        engine: EngineArgs,
    },
    /// Lists the GPU adapters wgpu sees (choose one with WGPU_ADAPTER_NAME=substring).
    Devices,
    /// Runs arms on the GPU and on the f64 CPU reference and prints the largest deviations;
    /// exits non-zero beyond tolerance.
    Check {
        #[command(flatten)]
        cfg: ConfigArgs,
        /// Number of arms (sets sim.arms).
        #[arg(long, default_value_t = 32)]
        arms: u64,
        /// Arms per GPU chunk (default: as many as the adapter's limits allow).
        #[arg(long, value_name = "N")]
        chunk_arms: Option<u64>,
    },
}

/// Entry point of the binary.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn dispatch(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Run {
            cfg,
            arms,
            engine,
            out,
        } => cmd_run(&cfg, arms, &engine, &out),
        Command::Trace { cfg, x0, out } => cmd_trace(&cfg, &x0, &out),
        Command::Validate { cfg } => cmd_validate(&cfg),
        Command::Reproduce {
            out,
            arms,
            seed,
            literal_only,
            engine,
        } => crate::reproduce::cmd_reproduce(&out, arms, seed, literal_only, &engine),
        Command::Sweep(args) => cmd_sweep(&args),
        Command::Devices => cmd_devices(),
        Command::Check {
            cfg,
            arms,
            chunk_arms,
        } => cmd_check(&cfg, arms, chunk_arms),
    }
}

/// Picks the engine; returns it with a note to print (and record) when `auto` fell back.
pub fn select_engine(args: &EngineArgs) -> anyhow::Result<(Box<dyn Engine>, Option<String>)> {
    engine::select(args.backend, args.chunk_arms)
}

fn cmd_run(
    cfg: &ConfigArgs,
    arms: Option<u64>,
    eargs: &EngineArgs,
    out: &Path,
) -> anyhow::Result<()> {
    let extra: Vec<String> = arms.map(|a| format!("sim.arms={a}")).into_iter().collect();
    let plan = cfg.plan(&extra)?;
    for w in &plan.warnings {
        eprintln!("warning: {w}");
    }
    let (mut eng, note) = select_engine(eargs)?;
    if let Some(n) = &note {
        eprintln!("{n}");
    }
    let total = plan.arms * plan.trials as u64 * plan.sim.steps as u64;
    let progress = Progress::new(total, !eargs.quiet, "run");
    let t0 = Instant::now();
    let result = runner::run_plan(eng.as_mut(), &plan, runner::DEFAULT_CHUNK, &progress)?;
    progress.finish();
    let verify = engine::verify_sample(eng.as_ref(), &plan, &result, eargs.verify)?;
    let wall = t0.elapsed().as_secs_f64();
    let note = eng.note().or(note);

    let stats = output::trial_stats(&result.records, plan.trials as usize);
    let trials_csv = output::trials_csv(&result.records)?;
    let mut man = output::manifest_base(&plan, "run");
    man.insert("backend".into(), json!(eng.backend()));
    man.insert("engine".into(), json!(eng.describe()));
    man.insert("backend_note".into(), json!(note));
    man.insert("adapter".into(), json!(eng.adapter_info()));
    man.insert(
        "timings".into(),
        json!({
            "wall_s": wall,
            "engine_s": result.engine_seconds,
            "arm_steps": result.arm_steps,
            "arm_steps_per_s": result.arm_steps as f64 / result.engine_seconds.max(1e-12),
        }),
    );
    man.insert("verify".into(), verify);
    output::prepare_dir(out)?;
    output::write_atomic(&out.join("trials.csv"), &trials_csv)?;
    output::write_json(&out.join("summary.json"), &output::summary_json(&stats))?;
    output::write_json(&out.join("manifest.json"), &serde_json::Value::Object(man))?;
    print_run_table(&stats);
    println!(
        "{} arms × {} trials × {} steps on {} in {:.2} s ({:.3e} arm-steps/s); wrote {}",
        plan.arms,
        plan.trials,
        plan.sim.steps,
        eng.describe(),
        result.engine_seconds,
        result.arm_steps as f64 / result.engine_seconds.max(1e-12),
        out.display()
    );
    Ok(())
}

/// Prints the per-trial table of a run: diverged share, tracking time and tail errors.
pub fn print_run_table(stats: &[output::TrialStats]) {
    let f = |v: Option<f64>, p: usize| v.map_or("-".to_string(), |x| format!("{x:.p$}"));
    println!("trial  diverged  t_track p50 [p5, p95] (s)   tail1 p50 (rad)  tail2 p50 (rad)");
    for s in stats {
        let t = &s.metrics[8];
        println!(
            "{:>5}  {:>7.1}%  {:>6} [{:>6}, {:>6}]        {:>10}       {:>10}",
            s.trial,
            100.0 * s.diverged as f64 / s.arms.max(1) as f64,
            f(t.p50, 3),
            f(t.p5, 3),
            f(t.p95, 3),
            s.metrics[4].p50.map_or("-".into(), |x| format!("{x:.2e}")),
            s.metrics[5].p50.map_or("-".into(), |x| format!("{x:.2e}")),
        );
    }
}

/// Parses `q1,q2,qd1,qd2`.
pub fn parse_state(flag: &str, s: &str) -> anyhow::Result<Vector4<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("{flag} {s}: expected four numbers q1,q2,qd1,qd2"))?;
    if v.len() != 4 || !v.iter().all(|x| x.is_finite()) {
        bail!("{flag} {s}: expected four finite numbers q1,q2,qd1,qd2");
    }
    Ok(Vector4::new(v[0], v[1], v[2], v[3]))
}

fn cmd_trace(cfg: &ConfigArgs, x0: &[String], out: &Path) -> anyhow::Result<()> {
    let plan = cfg.plan(&["sim.arms=1".to_string()])?;
    for w in &plan.warnings {
        eprintln!("warning: {w}");
    }
    let states: Vec<Vector4<f64>> = x0
        .iter()
        .map(|s| parse_state("--x0", s))
        .collect::<anyhow::Result<_>>()?;
    let need = plan.states_per_arm();
    let states = match states.len() {
        1 => vec![states[0]; need],
        n if n == need => states,
        n if n == plan.trials as usize && need == n + 1 => {
            let mut s = states;
            s.push(s[n - 1]);
            s
        }
        n => bail!("--x0 given {n} times: give it once, or once per trial ({need} with law.reference = {:?})", plan.config.law.reference),
    };
    let tr = trace::trace_arm(&plan, 0, &states);
    let csv = trace::trace_csv(&tr)?;
    let mut man = output::manifest_base(&plan, "trace");
    man.insert("backend".into(), json!("cpu"));
    man.insert(
        "x0".into(),
        json!(states
            .iter()
            .map(|s| [s[0], s[1], s[2], s[3]])
            .collect::<Vec<_>>()),
    );
    output::prepare_dir(out)?;
    output::write_atomic(&out.join("trace.csv"), &csv)?;
    let shown = crate::report::traced_trials(plan.trials);
    crate::plot::lines(
        &out.join("trace.svg"),
        "Joint angles q and desired q_d over time",
        &crate::report::trace_panels(&tr, &shown),
    )?;
    output::write_json(&out.join("manifest.json"), &serde_json::Value::Object(man))?;
    println!("trial  t_track (s)  sup1 (rad)  sup2 (rad)  tail1 (rad)  tail2 (rad)");
    for (j, o) in tr.outcomes.iter().enumerate() {
        match o.metrics() {
            Some(m) => println!(
                "{j:>5}  {:>11.3}  {:>10.3e}  {:>10.3e}  {:>11.3e}  {:>11.3e}",
                m.t_track, m.sup[0], m.sup[1], m.tail[0], m.tail[1]
            ),
            None => println!("{j:>5}  diverged"),
        }
    }
    println!(
        "wrote {} and {}",
        out.join("trace.csv").display(),
        out.join("trace.svg").display()
    );
    Ok(())
}

fn cmd_validate(cfg: &ConfigArgs) -> anyhow::Result<()> {
    let plan = cfg.plan(&[])?;
    let toml = toml::to_string(&plan.config).context("cannot print the config")?;
    println!("# resolved configuration\n{toml}");
    let s = &plan.stability;
    println!("# checks");
    println!(
        "control steps per trial S = {}; tail from sample {}",
        plan.sim.steps, plan.sim.tail_start
    );
    println!(
        "stiffest closed-loop mode |λ| = {:.2} 1/s; λ·h = {:.4} (RK4 bound {:.3}); smallest stable sim.substeps = {}",
        s.lambda,
        s.lambda_h,
        crate::plan::RK4_REAL_BOUND,
        s.min_substeps
    );
    println!(
        "rho of eq. 16: sup ‖I − M⁻¹Γd‖ = {:.2} (printed form); ‖I − Γd‖ = {:.2} (U-model, B = [0; I]); Lemma 1 needs < 1",
        plan.rho.eq16, plan.rho.u_model
    );
    println!(
        "arm-steps: {} arms × {} trials × {} steps = {:.3e}; stored command on a GPU: {:.1} MiB",
        plan.arms,
        plan.trials,
        plan.sim.steps,
        (plan.arms * plan.trials as u64 * plan.sim.steps as u64) as f64,
        (plan.arms * plan.sim.steps as u64 * 8) as f64 / (1024.0 * 1024.0)
    );
    for w in &plan.warnings {
        println!("warning: {w}");
    }
    println!("ok");
    Ok(())
}

/// Options of `sweep`.
#[derive(Args, Debug)]
pub struct SweepArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// A grid axis KEY=VALUES: VALUES is v1,v2,... or start:stop:count; KEY an alias (gamma,
    /// gamma_p, gamma_d, gamma1, gamma_p2, a, h, ...) or any numeric key path (repeatable).
    #[arg(long = "grid", value_name = "KEY=VALUES")]
    pub grid: Vec<String>,
    /// Monte Carlo arms per grid point (sets sweep.arms_per_point).
    #[arg(long, value_name = "N")]
    pub arms_per_point: Option<u64>,
    /// What best.json minimises: STAT-METRIC (e.g. p95-t-track, p50-tail), diverged, or itc-STAT
    /// (sets sweep.objective).
    #[arg(long, value_name = "OBJECTIVE")]
    pub objective: Option<String>,
    /// The summary drawn in heatmap.svg, as an objective (default: the objective).
    #[arg(long, value_name = "OBJECTIVE")]
    pub heatmap: Option<String>,
    /// The heatmap's two axes X,Y by name (default: the first two axes).
    #[arg(long, value_name = "X,Y")]
    pub heatmap_axes: Option<String>,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Output directory.
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
}

fn cmd_sweep(a: &SweepArgs) -> anyhow::Result<()> {
    use crate::report;
    use crate::sweep;
    let sets = a.cfg.overrides();
    let (base, _) = config::load(a.cfg.config.as_deref(), &a.cfg.preset, &sets)?;
    let file_axes = sweep::axes_from_config(&base.sweep.grid)?;
    let cli_axes = a
        .grid
        .iter()
        .map(|g| sweep::parse_grid_arg(g))
        .collect::<Result<Vec<_>, _>>()?;
    let axes = sweep::combine_axes(file_axes, cli_axes)?;
    let arms = a.arms_per_point.unwrap_or(base.sweep.arms_per_point);
    let obj_name = a.objective.clone().unwrap_or(base.sweep.objective.clone());
    let objective = sweep::Objective::parse(&obj_name)?;
    let heat_value = match &a.heatmap {
        Some(h) => sweep::Objective::parse(h).map_err(|e| {
            anyhow::anyhow!("{}", e.to_string().replace("--objective", "--heatmap"))
        })?,
        None => objective.clone(),
    };
    let heat_axes = match &a.heatmap_axes {
        Some(s) => {
            let names: Vec<&str> = s.split(',').map(str::trim).collect();
            let find = |n: &str| axes.iter().position(|x| x.name == n);
            match names.as_slice() {
                [x, y] if x != y => match (find(x), find(y)) {
                    (Some(ix), Some(iy)) => Some((ix, iy)),
                    _ => bail!(
                        "--heatmap-axes {s}: both must be grid axes (have: {})",
                        axes.iter()
                            .map(|x| x.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                },
                _ => bail!("--heatmap-axes {s}: expected two different axis names X,Y"),
            }
        }
        None => (axes.len() >= 2).then_some((0, 1)),
    };
    let points = sweep::build_points(&base, &axes, arms)?;
    let mut warned: Vec<String> = Vec::new();
    for p in &points {
        for w in &p.plan.warnings {
            if !warned.contains(w) {
                eprintln!(
                    "warning: grid point {} ({}): {w}",
                    p.index,
                    sweep::point_label(&axes, &p.values)
                );
                warned.push(w.clone());
            }
        }
    }
    let (mut eng, note) = select_engine(&a.engine)?;
    if let Some(n) = &note {
        eprintln!("{n}");
    }
    let total: u64 = points
        .iter()
        .map(|p| arms * p.plan.trials as u64 * p.plan.sim.steps as u64)
        .sum();
    let sizes: Vec<u64> = points
        .iter()
        .map(|p| p.plan.trials as u64 * p.plan.sim.steps as u64)
        .collect();
    let mut progress = Progress::new(total, !a.engine.quiet, "sweep");
    if sizes.iter().all(|s| *s == sizes[0]) {
        progress = progress.with_arm_size(sizes[0]);
    }
    let t0 = Instant::now();
    let run = sweep::run_points(
        eng.as_mut(),
        &points,
        arms,
        runner::DEFAULT_CHUNK,
        &progress,
    )?;
    progress.finish();
    let verify = sweep::verify_on_cpu(eng.backend(), &points, &run.records, a.engine.verify)?;
    let stats: Vec<sweep::PointStats> = points
        .iter()
        .zip(&run.records)
        .map(|(p, r)| sweep::point_stats(&p.plan, r))
        .collect();
    let order = sweep::rank(&objective, &stats);

    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(output::trials_header(true))?;
    for (p, recs) in run.records.iter().enumerate() {
        for r in recs {
            output::write_arm_rows(&mut w, Some(p as u64), r.arm, r)?;
        }
    }
    let trials_csv = w.into_inner()?;
    let points_csv = sweep::points_csv(&axes, &points)?;
    let summary_csv = sweep::summary_csv(&axes, &points, &stats)?;
    let conv_csv = sweep::convergence_csv(&axes, &points, &stats)?;
    let best = sweep::best_json(&axes, &points, &stats, &objective, &order, 10);
    let wall = t0.elapsed().as_secs_f64();
    let rate = run.arm_steps as f64 / run.engine_seconds.max(1e-12);

    let mut man = output::manifest_base(&points[0].plan, "sweep");
    man.insert("arms".into(), json!(arms * points.len() as u64));
    man.insert("arms_per_point".into(), json!(arms));
    man.insert("points".into(), json!(points.len()));
    man.insert(
        "axes".into(),
        json!(axes
            .iter()
            .map(|x| json!({"name": x.name, "keys": x.targets.iter().map(|t| t.display()).collect::<Vec<_>>(), "values": x.values}))
            .collect::<Vec<_>>()),
    );
    man.insert(
        "config".into(),
        serde_json::to_value(&base).unwrap_or_default(),
    );
    man.insert("objective".into(), json!(objective.name()));
    man.insert("backend".into(), json!(eng.backend()));
    man.insert("engine".into(), json!(eng.describe()));
    man.insert("backend_note".into(), json!(note));
    man.insert("warnings".into(), json!(warned));
    man.insert("verify".into(), verify);
    man.insert(
        "timings".into(),
        json!({
            "wall_s": wall,
            "engine_s": run.engine_seconds,
            "arm_steps": run.arm_steps,
            "arm_steps_per_s": rate,
            "batches": run.batches,
        }),
    );
    output::prepare_dir(&a.out)?;
    output::write_atomic(&a.out.join("points.csv"), &points_csv)?;
    output::write_atomic(&a.out.join("trials.csv"), &trials_csv)?;
    output::write_atomic(&a.out.join("summary.csv"), &summary_csv)?;
    output::write_atomic(&a.out.join("convergence.csv"), &conv_csv)?;
    output::write_json(&a.out.join("best.json"), &best)?;
    let heat = heat_axes.map(|(x, y)| report::HeatmapSpec {
        value: heat_value.clone(),
        x_axis: x,
        y_axis: y,
    });
    let figs = report::write_plots(
        &a.out,
        &axes,
        &points,
        &stats,
        &run.records,
        &order,
        &objective,
        heat.as_ref(),
    )?;
    let argv: Vec<String> = std::env::args().collect();
    let toml_text = toml::to_string(&base).unwrap_or_default();
    let info = report::ReportInfo {
        backend: eng.backend(),
        engine: &eng.describe(),
        seed: base.sim.seed,
        arms_per_point: arms,
        trials: base.sim.trials,
        wall_s: wall,
        arm_steps_per_s: rate,
        config_toml: &toml_text,
        argv: &argv,
    };
    let md = report::report_md(&info, &axes, &points, &stats, &objective, &order, &figs, 10);
    output::write_atomic(&a.out.join("report.md"), md.as_bytes())?;
    output::write_json(
        &a.out.join("manifest.json"),
        &serde_json::Value::Object(man),
    )?;

    println!(
        "rank  point  objective {} ({})  params",
        objective.name(),
        objective.unit()
    );
    for (r, &i) in order.iter().take(5).enumerate() {
        println!(
            "{:>4}  {:>5}  {:>12}  {}",
            r + 1,
            i,
            stats[i]
                .trials
                .last()
                .and_then(|_| objective.value(&stats[i]))
                .map_or("-".to_string(), crate::plot::fmt_num),
            sweep::point_label(&axes, &points[i].values)
        );
    }
    println!(
        "{} points × {} arms × {} trials on {} in {:.2} s ({:.3e} arm-steps/s); wrote {}",
        points.len(),
        arms,
        base.sim.trials,
        eng.describe(),
        run.engine_seconds,
        rate,
        a.out.display()
    );
    Ok(())
}

fn cmd_devices() -> anyhow::Result<()> {
    let inst = engine::gpu::instance();
    let all = engine::gpu::adapters(&inst);
    if all.is_empty() {
        println!("no GPU adapters found (install a Vulkan driver, e.g. Mesa lavapipe)");
        return Ok(());
    }
    println!("name | backend | type | driver | max storage binding (MiB) | max buffer (MiB) | storage buffers/stage | workgroups/dim");
    for a in &all {
        let i = a.get_info();
        let l = a.limits();
        println!(
            "{} | {:?} | {:?} | {} {} | {} | {} | {} | {}",
            i.name,
            i.backend,
            i.device_type,
            i.driver,
            i.driver_info,
            l.max_storage_buffer_binding_size >> 20,
            l.max_buffer_size >> 20,
            l.max_storage_buffers_per_shader_stage,
            l.max_compute_workgroups_per_dimension
        );
    }
    match engine::gpu::choose_adapter(&inst) {
        Ok(a) => println!("the GPU engine would use: {}", a.get_info().name),
        Err(e) => println!("the GPU engine would not run: {e}"),
    }
    Ok(())
}

fn cmd_check(cfg: &ConfigArgs, arms: u64, chunk_arms: Option<u64>) -> anyhow::Result<()> {
    let plan = cfg.plan(&[format!("sim.arms={arms}")])?;
    for w in &plan.warnings {
        eprintln!("warning: {w}");
    }
    let mut gpu = engine::gpu::GpuEngine::new(chunk_arms, false)
        .map_err(|e| anyhow::anyhow!("check needs the GPU engine: {e}"))?;
    let mut cpu = engine::cpu::CpuEngine::default();
    let g = runner::run_plan(&mut gpu, &plan, runner::DEFAULT_CHUNK, &Progress::hidden())?;
    let c = runner::run_plan(&mut cpu, &plan, runner::DEFAULT_CHUNK, &Progress::hidden())?;
    let mut c32 = engine::cpu::CpuEngine {
        precision: engine::cpu::Precision::F32,
    };
    let c32 = runner::run_plan(&mut c32, &plan, runner::DEFAULT_CHUNK, &Progress::hidden())?;
    let mut dev = engine::compare::Deviation::new(plan.sim.dt);
    let mut dev32 = engine::compare::Deviation::new(plan.sim.dt);
    for ((gr, cr), fr) in g.records.iter().zip(&c.records).zip(&c32.records) {
        dev.add(gr.arm, &gr.outcomes, &cr.outcomes);
        dev32.add(fr.arm, &fr.outcomes, &cr.outcomes);
    }
    println!(
        "{} arms × {} trials × {} steps: {} on {}, f64 CPU reference",
        plan.arms,
        plan.trials,
        plan.sim.steps,
        gpu.backend(),
        gpu.describe()
    );
    print!("{}", dev.table_with(Some(&dev32)));
    println!(
        "tolerance: |gpu-cpu| <= {:e} rad + {:e}·|cpu| for error metrics, {} control steps ({} s) for t_track",
        engine::compare::ERR_ABS_TOL,
        engine::compare::ERR_REL_TOL,
        engine::compare::T_TRACK_TOL_STEPS,
        engine::compare::T_TRACK_TOL_STEPS * plan.sim.dt
    );
    if !dev.ok() {
        let hint = if dev32.ok() {
            "the f32 CPU engine is within tolerance: look for a GPU bug"
        } else {
            "the f32 CPU engine deviates beyond tolerance too: f32 rounding amplified by an ill-conditioned configuration (see docs/gpu.md)"
        };
        bail!(
            "check: {} metric values beyond tolerance and {} divergence flags disagree; {hint}",
            dev.beyond,
            dev.flag_mismatch.len()
        );
    }
    println!("ok: within tolerance, divergence flags agree");
    Ok(())
}

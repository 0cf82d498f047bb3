//! `ilcsweep devices` and `ilcsweep check`: the GPU adapters, and the GPU engine against the f64
//! CPU reference.

use anyhow::bail;

use crate::engine::{self, Engine};

use crate::cli::args::{engine_options, ConfigArgs};
use crate::engine::options::{AdapterChoice, Backend, EngineFlags, EngineOptions};
use crate::engine::progress::Progress;
use crate::study::{chaos, runner, verify};

/// The GPU engine's settings for `devices` and `check`: the environment's, with `check`'s
/// `--chunk-arms`.
fn gpu_options(chunk_arms: Option<u64>) -> anyhow::Result<EngineOptions> {
    let flags = EngineFlags {
        backend: Backend::Gpu,
        chunk_arms,
        ..EngineFlags::default()
    };
    engine_options(&flags, None)
}

pub fn cmd_devices() -> anyhow::Result<()> {
    let opts = gpu_options(None)?;
    let inst = engine::gpu::instance();
    let all = engine::gpu::adapters(&inst);
    if all.is_empty() {
        println!("no GPU adapters found (install a Vulkan driver, e.g. Mesa lavapipe)");
        return Ok(());
    }
    println!("# | name | backend | type | vendor:device | PCI bus | driver | max storage binding (MiB) | max buffer (MiB) | storage buffers/stage | workgroups/dim");
    for (n, a) in all.iter().enumerate() {
        let i = a.get_info();
        let l = a.limits();
        println!(
            "{n} | {} | {:?} | {:?} | {:04x}:{:04x} | {} | {} {} | {} | {} | {} | {}",
            i.name,
            i.backend,
            i.device_type,
            i.vendor,
            i.device,
            if i.device_pci_bus_id.is_empty() {
                "-"
            } else {
                &i.device_pci_bus_id
            },
            i.driver,
            i.driver_info,
            l.max_storage_buffer_binding_size >> 20,
            l.max_buffer_size >> 20,
            l.max_storage_buffers_per_shader_stage,
            l.max_compute_workgroups_per_dimension
        );
    }
    match engine::gpu::choose_adapter(&inst, &opts.adapter) {
        Ok((n, a)) => {
            println!(
                "the GPU engine would use: {n} ({}); pick another with --adapter N or ILCSWEEP_ADAPTER=N",
                a.get_info().name
            );
            print_numerics(n, &opts);
        }
        Err(e) => println!("the GPU engine would not run: {e}"),
    }
    Ok(())
}

/// One dispatch on adapter `n`: what WGSL leaves to the implementation (docs/gpu.md).
fn print_numerics(n: usize, opts: &EngineOptions) {
    let opts = EngineOptions {
        adapter: AdapterChoice {
            index: Some(("--adapter", n.to_string())),
            ..AdapterChoice::default()
        },
        ..opts.clone()
    };
    let r = engine::gpu::GpuEngine::with_options(&opts).and_then(|g| g.numerics());
    match r {
        Ok(m) => {
            let logs: Vec<String> = m
                .log_near_one
                .iter()
                .map(|(k, v)| format!("{k}:{v:e}"))
                .collect();
            println!(
                "numerics of adapter {n}: log(1 - k*2^-24) for k = {} (exact -k*5.96e-8; WGSL allows 4.8e-7); fma fused: {}; a*b+c contracted: {}",
                logs.join(" "),
                yes(m.fma_fused),
                yes(m.mul_add_contracted)
            );
        }
        Err(e) => println!("numerics of adapter {n}: probe failed: {e}"),
    }
}

fn yes(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

/// `ilcsweep check`: every arm on the GPU and on the f64 CPU reference, compared as a run's
/// verify compares them (`study::verify::check_all`): a well-conditioned case arm by arm within
/// the tolerances of `engine::compare`, a chaotic one by distribution. Exits 1 only on a real
/// disagreement.
pub fn cmd_check(cfg: &ConfigArgs, arms: u64, chunk_arms: Option<u64>) -> anyhow::Result<()> {
    let plan = cfg.plan(&[format!("sim.arms={arms}")])?;
    if plan.sim.steps > engine::gpu::MAX_GPU_STEPS {
        crate::usage!(
            "check runs the GPU engine: {}",
            engine::gpu::GpuError::StepsBeyondF32(plan.sim.steps)
        );
    }
    for w in &plan.warnings {
        eprintln!("warning: {w}");
    }
    let opts =
        gpu_options(chunk_arms).map_err(|e| anyhow::anyhow!("check needs the GPU engine: {e}"))?;
    let mut gpu = engine::gpu::GpuEngine::with_options(&opts)
        .map_err(|e| anyhow::anyhow!("check needs the GPU engine: {e}"))?;
    if let Some(why) = gpu.refuses(plan.sim.steps) {
        crate::usage!("check: {why}");
    }
    let batch = gpu.preferred_chunk();
    let g = runner::run_plan(&mut gpu, &plan, batch, &Progress::hidden())?;
    let r = verify::check_all(&plan, &g.records)?;
    println!(
        "{} arms × {} trials × {} steps: {} on {}, f64 CPU reference",
        plan.arms,
        plan.trials,
        plan.sim.steps,
        gpu.backend(),
        gpu.describe()
    );
    print!("{}", r.dev.table_with(Some(&r.f32_dev)));
    println!(
        "tolerance: |gpu-cpu| <= {:e} rad + {:e}·|cpu| for error metrics, {} control steps ({} s) for t_track",
        engine::compare::ERR_ABS_TOL,
        engine::compare::ERR_REL_TOL,
        engine::compare::T_TRACK_TOL_STEPS,
        engine::compare::T_TRACK_TOL_STEPS * plan.sim.dt
    );
    match &r.distribution {
        None if !r.agrees => bail!(
            "check: {} metric values beyond tolerance and {} divergence flags disagree in a well-conditioned case (f64 with x(0) moved by {:e} and the f32 CPU engine stay within tolerance): look for a GPU bug (docs/gpu.md)",
            r.dev.beyond,
            r.dev.flag_mismatch.len(),
            chaos::PERTURBATION
        ),
        None => println!("ok: within tolerance, divergence flags agree"),
        Some(d) => print_distribution(d, r.agrees)?,
    }
    Ok(())
}

/// A chaotic case's comparison by distribution, per trial, and its verdict (an error when GPU
/// and f64 differ in distribution).
fn print_distribution(d: &serde_json::Value, agrees: bool) -> anyhow::Result<()> {
    println!(
        "chaotic case (f64 with x(0) moved by {:e}, scaled to f32 rounding, or the f32 CPU engine departs beyond tolerance): the deviations above are rounding amplified, not judged; compared by distribution over {} arms, each test at level {:.2e} (family {}):",
        chaos::PERTURBATION,
        d["arms"],
        d["level_per_test"].as_f64().unwrap_or(f64::NAN),
        d["family_level"]
    );
    println!("trial | t* KS p | finished gpu/f64 | diverged gpu/f64 | diverged share gpu-f64 (interval) | agree");
    let empty = Vec::new();
    let per_trial = d["per_trial"].as_array().unwrap_or(&empty);
    let mut bad = Vec::new();
    for t in per_trial {
        let ci = &t["diverged_share_diff_interval"];
        println!(
            "{} | {:.3e} | {}/{} | {}/{} | [{:.3}, {:.3}] | {}",
            t["trial"],
            t["t_track_ks_p"].as_f64().unwrap_or(f64::NAN),
            t["finished"][0],
            t["finished"][1],
            t["diverged"][0],
            t["diverged"][1],
            ci[0].as_f64().unwrap_or(f64::NAN),
            ci[1].as_f64().unwrap_or(f64::NAN),
            if t["agree"] == true { "yes" } else { "no" }
        );
        if t["agree"] != true {
            bad.push(t["trial"].to_string());
        }
    }
    if !agrees {
        bail!(
            "check: in a chaotic case the GPU's t* or diverged share differ in distribution from the f64 reference (trial {}); look for a GPU bug (docs/gpu.md)",
            bad.join(", ")
        );
    }
    println!("ok: a chaotic case, and GPU and f64 agree in distribution (t* and diverged share, every trial)");
    Ok(())
}

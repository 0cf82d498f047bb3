//! `ilcsweep devices` and `ilcsweep check`: the GPU adapters, and the GPU engine against the f64
//! CPU reference.

use anyhow::bail;

use crate::engine::{self, Engine};

use crate::cli::args::ConfigArgs;
use crate::engine::progress::Progress;
use crate::study::runner;

pub fn cmd_devices() -> anyhow::Result<()> {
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
    match engine::gpu::choose_adapter(&inst, None) {
        Ok((n, a)) => {
            println!(
                "the GPU engine would use: {n} ({}); pick another with --adapter N or ILCSWEEP_ADAPTER=N",
                a.get_info().name
            );
            print_numerics(n);
        }
        Err(e) => println!("the GPU engine would not run: {e}"),
    }
    Ok(())
}

/// One dispatch on adapter `n`: what WGSL leaves to the implementation (docs/gpu.md).
fn print_numerics(n: usize) {
    let opts = engine::gpu::GpuOptions {
        adapter: Some(n),
        ..Default::default()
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

pub fn cmd_check(cfg: &ConfigArgs, arms: u64, chunk_arms: Option<u64>) -> anyhow::Result<()> {
    let plan = cfg.plan(&[format!("sim.arms={arms}")])?;
    for w in &plan.warnings {
        eprintln!("warning: {w}");
    }
    let mut gpu = engine::gpu::GpuEngine::new(chunk_arms, false)
        .map_err(|e| anyhow::anyhow!("check needs the GPU engine: {e}"))?;
    let mut cpu = engine::cpu::CpuEngine::default();
    let batch = gpu.preferred_chunk();
    let g = runner::run_plan(&mut gpu, &plan, batch, &Progress::hidden())?;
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

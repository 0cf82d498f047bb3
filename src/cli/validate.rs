//! `ilcsweep validate`: the resolved configuration, the stability check and ρ of eq. 16.

use anyhow::Context;

use crate::cli::args::ConfigArgs;

pub fn cmd_validate(cfg: &ConfigArgs) -> anyhow::Result<()> {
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
        crate::setup::stability::RK4_REAL_BOUND,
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

//! `ilcsweep validate`: the resolved configuration, the stability check and ρ of eq. 16.

use anyhow::Context;

use crate::cli::args::ConfigArgs;
use crate::setup::cases::kebab;
use crate::setup::plan::Plan;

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
    println!("{}", pulse_line(&plan));
    if let Some(k) = &plan.ilc_check {
        println!(
            "monotone convergence of law.kind = {} (nominal model, lifted 2-norm): {}: joint 1 {:.4}, joint 2 {:.4}, bound {}: {}",
            kebab(&plan.config.law.kind),
            k.what,
            k.value[0],
            k.value[1],
            k.bound,
            if k.holds { "holds" } else { "does not hold" }
        );
    }
    println!(
        "{}",
        sample_size_line(plan.arms, plan.config.sweep.arms_per_point)
    );
    println!("{}", plan.config.plant.mismatch.describe());
    for w in &plan.warnings {
        println!("warning: {w}");
    }
    println!("ok");
    Ok(())
}

/// One line on the arms a quantile objective's 95% interval needs for a finite upper end
/// (sweep and tune rankings; docs/sweep.md, "Intervals").
pub fn sample_size_line(arms: u64, per_point: u64) -> String {
    let need = |q: f64| {
        crate::stats::interval::arms_for_finite_upper(q).map_or("never".into(), |n| n.to_string())
    };
    format!(
        "arms for a finite 95% interval of a ranking's quantile: p50 {}, p95 {}, p99 {}, max {} (here: {arms} arms in a run, {per_point} per sweep point)",
        need(50.0),
        need(95.0),
        need(99.0),
        need(100.0)
    )
}

/// One line on the rectifying pulse: the area the law applies in each trial (trials numbered
/// from 1; runs of equal areas merged, and at most 24 entries shown).
pub fn pulse_line(plan: &Plan) -> String {
    let l = &plan.config.law;
    let areas = plan.pulse_areas();
    let shown: Vec<String> = areas.iter().map(|a| format!("{:.4}", a.2)).collect();
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < areas.len() {
        let mut k = i;
        while k + 1 < areas.len() && shown[k + 1] == shown[i] {
            k += 1;
        }
        let trials = if k == i {
            format!("{}", areas[i].0)
        } else {
            format!("{}-{}", areas[i].0, areas[k].0)
        };
        parts.push(format!("{trials}: {}", shown[i]));
        i = k + 1;
    }
    if parts.len() > 24 {
        let n = parts.len();
        parts.splice(12..n - 1, ["...".to_string()]);
    }
    let dt = plan.sim.dt;
    let short = areas
        .iter()
        .find(|a| a.1 > 0.0 && a.1 < dt)
        .map_or(String::new(), |a| {
            format!(
                "; from trial {} the window is shorter than the control period ({} ms)",
                a.0,
                dt * 1e3
            )
        });
    format!(
        "rectifying pulse (law.rectify = {}, law.pulse = {}): area applied per trial (eq. 14: 1), trial: area {}{short}",
        kebab(&l.rectify),
        kebab(&l.pulse),
        parts.join(", ")
    )
}

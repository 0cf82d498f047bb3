//! `ilcsweep trace`: one arm, every control step.

use std::path::Path;

use anyhow::bail;
use nalgebra::Vector4;
use serde_json::json;

use crate::cli::args::{parse_state, ConfigArgs};
use crate::output::{files, run};
use crate::study::trace;

pub fn cmd_trace(cfg: &ConfigArgs, x0: &[String], out: &Path) -> anyhow::Result<()> {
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
    let mut man = run::manifest_base(&plan, "trace");
    man.insert("backend".into(), json!("cpu"));
    man.insert(
        "x0".into(),
        json!(states
            .iter()
            .map(|s| [s[0], s[1], s[2], s[3]])
            .collect::<Vec<_>>()),
    );
    files::prepare_dir(out)?;
    files::write_atomic(&out.join("trace.csv"), &csv)?;
    let shown = crate::output::figures::traced_trials(plan.trials);
    crate::output::plot::lines(
        &out.join("trace.svg"),
        "Joint angles q and desired q_d over time",
        &crate::output::figures::trace_panels(&tr, &shown),
    )?;
    files::write_json(&out.join("manifest.json"), &serde_json::Value::Object(man))?;
    println!("{}", crate::cli::validate::pulse_line(&plan));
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

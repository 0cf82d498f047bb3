//! One arm, every control step, on the f64 CPU reference (`trace`): from given initial states,
//! or replaying one arm of a finished run or sweep exactly (`study::replay`); writes trace.csv,
//! trials.csv, trace.svg and manifest.json. The command line and the Python package print or
//! read what it returns.

use std::path::{Path, PathBuf};

use nalgebra::Vector4;

use crate::engine::EngineKind;
use crate::output::{figures, files, run_files};
use crate::setup::plan::{ArmJob, Plan};
use crate::study::manifest::{Manifest, ReplayRecord};
use crate::study::replay::{self, Agreement, RecordedTrial, Replay};
use crate::study::trace::{self, Trace};

/// What is traced: the plan, the arm's job, every initial state (one per trial, and the one
/// after the last with law.reference = next), and for a replay its source and recorded rows.
pub struct Subject {
    pub plan: Plan,
    pub job: ArmJob,
    pub states: Vec<Vector4<f64>>,
    pub replay: Option<(Replay, Vec<RecordedTrial>)>,
}

/// A finished trace: what was traced, every step, and for a replay how it agrees with the
/// study's rows.
pub struct TraceDone {
    pub subject: Subject,
    pub trace: Trace,
    pub agreement: Option<Agreement>,
    pub out: PathBuf,
}

/// Traces `s` into `out` (trace.csv, trials.csv, trace.svg, manifest.json with `argv`).
pub fn trace(s: Subject, out: &Path, argv: Vec<String>) -> anyhow::Result<TraceDone> {
    for w in &s.plan.warnings {
        crate::engine::notes::note(&format!("warning: {w}"));
    }
    let tr = trace::trace_job(&s.plan, &s.job);
    let agreement = s
        .replay
        .as_ref()
        .map(|(_, rows)| replay::agreement(rows, &tr.outcomes));
    let csv = trace::trace_csv(&tr)?;
    let point = s
        .replay
        .as_ref()
        .and_then(|(r, _)| r.point.as_ref().map(|p| p.0));
    let record = trace::trace_record(&s.job, &tr);
    let trials = run_files::arm_trials_csv(point, &record, &s.job.setup.plant)?;
    let man = manifest(&s, agreement.as_ref(), argv);
    files::prepare_dir(out)?;
    files::write_atomic(&out.join("trace.csv"), &csv)?;
    files::write_atomic(&out.join("trials.csv"), &trials)?;
    figures::write_trace_svg(&out.join("trace.svg"), &tr, s.plan.trials)?;
    files::write_json(&out.join("manifest.json"), &man.to_value())?;
    Ok(TraceDone {
        subject: s,
        trace: tr,
        agreement,
        out: out.to_path_buf(),
    })
}

/// Given initial states: the plan's arm 0 (sim.arms = 1) from `given` ([`x0_states`]).
pub fn from_x0(plan: Plan, given: Vec<Vector4<f64>>) -> anyhow::Result<Subject> {
    let states = x0_states(&plan, given)?;
    let job = plan.job_with_states(0, &states);
    Ok(Subject {
        plan,
        job,
        states,
        replay: None,
    })
}

/// Arm `arm` (at grid point `point`) of the run or sweep that wrote `dir`: its plan rebuilt,
/// the arm's job as the study had it, checked against its rows' initial states.
pub fn from_dir(dir: &Path, arm: u64, point: Option<u64>) -> anyhow::Result<Subject> {
    // Whatever DIR lacks (manifest.json, its axes, trials.csv) is bad input, as is DIR itself.
    let bad_dir = |e: anyhow::Error| crate::setup::config::ConfigError::Usage(format!("{e:#}"));
    let r = replay::open(dir, arm, point).map_err(bad_dir)?;
    let rows = replay::recorded_trials(&r).map_err(bad_dir)?;
    let job = r.plan.job(arm);
    replay::check_states(&r, &job, &rows)?;
    if r.version != env!("CARGO_PKG_VERSION") {
        crate::engine::notes::note(&format!(
            "warning: {} was written by ilcsweep {}, this is {}",
            dir.display(),
            r.version,
            env!("CARGO_PKG_VERSION")
        ));
    }
    let states = (0..r.plan.states_per_arm() as u32)
        .map(|j| r.plan.initial_state(arm, j))
        .collect();
    Ok(Subject {
        plan: r.plan.clone(),
        job,
        states,
        replay: Some((r, rows)),
    })
}

/// The states of every trial from `--x0`: one state for all, or exactly one per trial (plus the
/// one after the last with law.reference = next). Never padded.
pub fn x0_states(plan: &Plan, given: Vec<Vector4<f64>>) -> anyhow::Result<Vec<Vector4<f64>>> {
    let need = plan.states_per_arm();
    match given.len() {
        1 => Ok(vec![given[0]; need]),
        n if n == need => Ok(given),
        n => {
            let k = plan.trials;
            let why = if need > k as usize {
                format!(
                    "one per trial of sim.trials = {k}, plus the state after the last trial, which law.reference = next compares with"
                )
            } else {
                format!("one per trial of sim.trials = {k}")
            };
            crate::usage!("--x0 given {n} times: give it once (the same state in every trial) or {need} times ({why})")
        }
    }
}

/// The trace's manifest.json: the shared parts, the arm, every initial state, its plant, and
/// for a replay where it came from and how it agrees.
fn manifest(s: &Subject, agreement: Option<&Agreement>, argv: Vec<String>) -> Manifest {
    let plant = (run_files::PLANT_COLUMNS.iter())
        .zip(run_files::plant_values(&s.job.setup.plant))
        .map(|(k, v)| (k.trim_start_matches("plant_").to_string(), v))
        .collect();
    Manifest {
        argv: Some(argv),
        backend: Some(EngineKind::Cpu),
        arm: Some(s.job.sample),
        x0: Some(
            s.states
                .iter()
                .map(|x| vec![x[0], x[1], x[2], x[3]])
                .collect(),
        ),
        plant: Some(plant),
        replay: s.replay.as_ref().map(|(r, _)| ReplayRecord {
            from: r.dir.display().to_string(),
            command: r.command.clone(),
            version: r.version.clone(),
            backend: r.backend_name().to_string(),
            arm: r.arm,
            point: r.point.as_ref().map(|p| p.0),
            params: r.point.as_ref().map(|p| p.1.clone()),
            agreement_with_trials_csv: agreement.copied(),
        }),
        ..Manifest::of_plan(&s.plan, "trace")
    }
}

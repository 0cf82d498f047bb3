//! `ilcsweep reproduce`: runs the paper's cases, verifies GPU cases against the f64 reference,
//! judges the claims and writes `results/paper/`.

use std::path::Path;

use crate::output::paper::{paper_facts, write_all};
use crate::physics::law::LawKind;
use crate::setup::cases::{all_cases, Case, Reading, Variant, TRIALS};
use crate::stats::claims::CaseResult;
use crate::study::cases::run_cases;
use crate::study::manifest::Manifest;

/// `ilcsweep reproduce`.
pub fn cmd_reproduce(
    out: &Path,
    arms: u64,
    seed: u64,
    literal_only: bool,
    eargs: &crate::cli::args::EngineArgs,
) -> anyhow::Result<()> {
    if arms == 0 {
        crate::usage!("--arms 0: need at least one arm per case");
    }
    let (mut engine, note) = crate::cli::args::select_engine(eargs)?;
    if let Some(n) = &note {
        eprintln!("{n}");
    }
    let cases: Vec<Case> = all_cases()
        .into_iter()
        .filter(|c| {
            !literal_only
                || c.dt.is_none()
                    && (c.reading == Reading::LITERAL
                        || c.variant == Variant::NoRectify && c.reading.law == LawKind::Current)
        })
        .collect();
    let t0 = std::time::Instant::now();
    let results = run_cases(
        engine.as_mut(),
        cases,
        arms,
        seed,
        eargs.quiet,
        eargs.verify,
    )?;
    let results: Vec<CaseResult> = results.into_iter().map(CaseResult::from).collect();
    let beyond = warn_beyond_tolerance(&results);
    let wall = t0.elapsed().as_secs_f64();
    let eps = results[0].plan.config.metrics.epsilon;
    let verify = (results.iter())
        .map(|r| (r.case.id(), r.verify.0.clone()))
        .collect::<serde_json::Map<_, _>>();
    let meta = Manifest {
        argv: Some(std::env::args().collect()),
        seed: Some(seed),
        arms_per_case: Some(arms),
        trials: Some(TRIALS),
        backend: Some(engine.backend()),
        engine: Some(engine.describe()),
        backend_note: Some(note),
        wall_s: Some(wall),
        cases: Some(results.iter().map(|r| r.case.id()).collect()),
        verify: Some(serde_json::Value::Object(verify)),
        verify_beyond_tolerance: Some(beyond),
        paper: Some(paper_facts()?),
        ..Manifest::new("reproduce")
    };
    let rows = write_all(out, &results, eps, &meta)?;
    for r in rows.iter().filter(|r| r.reading == Reading::LITERAL.id()) {
        println!(
            "claim {} vs {} ({} pulse): {}\n    {}",
            r.claim, r.comparison, r.pulse, r.verdict, r.measured
        );
    }
    println!(
        "{} cases × {arms} arms in {wall:.1} s on {}; wrote {}",
        results.len(),
        engine.describe(),
        out.display()
    );
    Ok(())
}

/// The cases where the GPU disagrees with f64 (verify's comparison), with one warning line naming them.
fn warn_beyond_tolerance(results: &[CaseResult]) -> Vec<String> {
    let beyond: Vec<String> = results
        .iter()
        .filter(|r| !r.verify.1)
        .map(|r| r.case.id())
        .collect();
    if !beyond.is_empty() {
        eprintln!(
            "warning: in {} of {} cases the GPU disagrees with the f64 CPU reference (arm by arm in a well-conditioned \
             case, by distribution in a chaotic one; manifest.json verify has the comparison): {}",
            beyond.len(),
            results.len(),
            beyond.join(", ")
        );
    }
    beyond
}

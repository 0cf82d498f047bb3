//! Uncertainty that varies between trials and the alignment regime (issue 27, items 1–2): a
//! disturbance whose amplitude and phase are redrawn per trial as AR(1) sequences
//! (`plant.disturbance.amplitude_sd`, `.phase_sd`, `.rho`), and `init.redraw = "alignment"`
//! (x_j(0) = x_{j−1}(T)). Their statistics, the lane engine bit for bit against the scalar
//! reference, independence of chunking, a trace that chains the trials, and the refusals.
//! (GPU against CPU: `gpu::mismatch_disturbance_noise_agree`.)

use ilcsweep::engine::cpu::CpuEngine;
use ilcsweep::engine::lanes::LaneEngine;
use ilcsweep::engine::ArmOutcomes;
use ilcsweep::setup::plan::Plan;
use ilcsweep::study::trace::trace_job;

use crate::common::refused;
use crate::ilc::{outcomes, plan};

/// The scalar reference's outcomes of `p`, after asserting that the lane engine gives them bit
/// for bit on its default and portable paths (and AVX2 where the CPU has it), for every chunk
/// size of `chunks`.
fn lanes_match_scalar(p: &Plan, chunks: &[u64]) -> Vec<ArmOutcomes> {
    let want = outcomes(&mut CpuEngine::default(), p, 64);
    for &chunk in chunks {
        let got = outcomes(&mut LaneEngine::default(), p, chunk);
        assert_eq!(got, want, "chunk {chunk}");
    }
    assert_eq!(
        outcomes(&mut LaneEngine::portable(), p, 64),
        want,
        "portable"
    );
    if let Some(mut e) = LaneEngine::avx2() {
        assert_eq!(outcomes(&mut e, p, 64), want, "AVX2");
    }
    want
}

const VARYING: [&str; 5] = [
    "plant.disturbance.amplitude=[1.0,0.5]",
    "plant.disturbance.amplitude_sd=[0.4,0.2]",
    "plant.disturbance.phase_sd=0.6",
    "plant.disturbance.rho=0.8",
    "plant.disturbance.omega=4",
];

/// Pearson correlation of two samples.
fn corr(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

#[test]
fn the_varying_disturbance_has_the_documented_statistics() {
    // 4,000 arms × 4 trials: each trial's amplitude has mean a and sd σ_a, the phase mean φ
    // and sd σ_φ, and consecutive trials correlate at ρ (two trials apart at ρ²). With 4,000
    // draws a sample correlation has sd ≈ 0.01 near 0.8, so 0.05 is 5 sd; a mean is within
    // 5·σ/√4000 ≈ 0.08σ.
    for rho in [0.0, 0.8] {
        let r = format!("plant.disturbance.rho={rho}");
        let mut sets = VARYING.to_vec();
        sets.extend(["sim.arms=4000", "sim.trials=4", "sim.t_end=0.2", &r]);
        let p = plan(&sets);
        let d: Vec<_> = (0..4000).map(|a| p.trial_disturbances(a)).collect();
        assert!(d.iter().all(|t| t.len() == 4));
        let amp = |j: usize| -> Vec<f64> { d.iter().map(|t| t[j].amplitude[0]).collect() };
        let phase = |j: usize| -> Vec<f64> { d.iter().map(|t| t[j].phase).collect() };
        for j in 0..4 {
            let a = amp(j);
            let m = a.iter().sum::<f64>() / 4000.0;
            let sd = (a.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 3999.0).sqrt();
            assert!(
                (m - 1.0).abs() < 0.08 * 0.4,
                "rho {rho}, trial {j}: mean {m}"
            );
            assert!(
                (sd / 0.4 - 1.0).abs() < 0.06,
                "rho {rho}, trial {j}: sd {sd}"
            );
            let ph = phase(j);
            let m = ph.iter().sum::<f64>() / 4000.0;
            assert!(m.abs() < 0.08 * 0.6, "rho {rho}, trial {j}: phase mean {m}");
        }
        let (c1, c2) = (corr(&amp(1), &amp(2)), corr(&amp(0), &amp(2)));
        assert!((c1 - rho).abs() < 0.05, "rho {rho}: lag-1 correlation {c1}");
        assert!(
            (c2 - rho * rho).abs() < 0.05,
            "rho {rho}: lag-2 correlation {c2}"
        );
        let cp = corr(&phase(2), &phase(3));
        assert!(
            (cp - rho).abs() < 0.05,
            "rho {rho}: phase lag-1 correlation {cp}"
        );
        // The three sequences are independent of each other.
        let cross = corr(&amp(1), &phase(1));
        assert!(
            cross.abs() < 0.05,
            "rho {rho}: amplitude–phase correlation {cross}"
        );
        // Nothing but the amplitude and the phase moves.
        let base = p.base.dist;
        assert!(d
            .iter()
            .flatten()
            .all(|x| x.omega == base.omega && x.constant == base.constant));
    }
    // Off by default: no per-trial disturbances, and the jobs are those of before.
    let p = plan(&["sim.arms=3"]);
    assert!((0..3).all(|a| p.job(a).dists.is_empty()));
}

#[test]
fn a_varying_disturbance_moves_the_results_and_the_lanes_match_the_scalar_reference() {
    let mut sets = VARYING.to_vec();
    sets.extend(["sim.arms=11", "sim.trials=3", "sim.t_end=1"]);
    let p = plan(&sets);
    // Bit for bit on every path of the lane engine, and whatever the chunking.
    let want = lanes_match_scalar(&p, &[64, 5, 1]);
    // The same arms under the fixed disturbance (σ = 0) differ, in every trial.
    let fixed = plan(&[
        "plant.disturbance.amplitude=[1.0,0.5]",
        "plant.disturbance.omega=4",
        "sim.arms=11",
        "sim.trials=3",
        "sim.t_end=1",
    ]);
    let plain = outcomes(&mut CpuEngine::default(), &fixed, 64);
    for (a, (v, f)) in want.iter().zip(&plain).enumerate() {
        for j in 0..3 {
            assert_ne!(
                v[j], f[j],
                "arm {a}, trial {j}: the variation changed nothing"
            );
        }
    }
    // A trial's disturbance depends on (seed, arm, trials up to it) alone: fewer trials give
    // the same first trials.
    let mut short = VARYING.to_vec();
    short.extend(["sim.arms=11", "sim.trials=2", "sim.t_end=1"]);
    let s = outcomes(&mut LaneEngine::default(), &plan(&short), 64);
    for (a, (l, w)) in s.iter().zip(&want).enumerate() {
        assert_eq!(l[..], w[..2], "arm {a}");
    }
}

#[test]
fn alignment_starts_each_trial_where_the_last_ended() {
    let sets = [
        "sim.arms=9",
        "sim.trials=4",
        "sim.t_end=1",
        "init.redraw=alignment",
        "law.reference=previous",
    ];
    let p = plan(&sets);
    for arm in [0u64, 5] {
        let job = p.job(arm);
        // Trial 1 from the arm's draw (as `once` would start), the later starts unknown (NaN)
        // until the trial before has run.
        let once = plan(&[
            "sim.arms=9",
            "sim.trials=4",
            "sim.t_end=1",
            "init.redraw=once",
        ]);
        assert_eq!(job.inputs[0].x0, once.job(arm).inputs[0].x0);
        assert!(job.inputs[1..]
            .iter()
            .all(|i| i.x0.iter().all(|x| x.is_nan())));
        let t = trace_job(&p, &job);
        assert!(
            t.outcomes.iter().all(|o| o.metrics().is_some()),
            "arm {arm} diverged"
        );
        let steps = p.sim.steps;
        for j in 1..4u32 {
            let end = t
                .samples
                .iter()
                .find(|s| s.trial == j - 1 && s.row.n == steps);
            let start = t.samples.iter().find(|s| s.trial == j && s.row.n == 0);
            let (end, start) = (end.unwrap(), start.unwrap());
            assert_eq!(start.row.x, end.row.x, "arm {arm}: trial {} start", j + 1);
        }
    }
    // The lane engine bit for bit as the scalar one, whatever the chunking; the trace's
    // outcomes are the engines'.
    let want = lanes_match_scalar(&p, &[64, 4, 1]);
    assert_eq!(trace_job(&p, &p.job(3)).outcomes, want[3]);
    // Alignment is not `once`: the results differ after trial 1.
    let once = plan(&[
        "sim.arms=9",
        "sim.trials=4",
        "sim.t_end=1",
        "init.redraw=once",
        "law.reference=previous",
    ]);
    let o = outcomes(&mut CpuEngine::default(), &once, 64);
    assert!(o
        .iter()
        .zip(&want)
        .all(|(a, b)| a[0] == b[0] && a[1] != b[1]));
}

#[test]
fn alignment_with_a_classical_law_and_varying_disturbance_together() {
    // Both at once, with a law that learns between trials on the engine: lanes = scalar.
    let mut sets = VARYING.to_vec();
    sets.extend([
        "sim.arms=10",
        "sim.trials=3",
        "sim.t_end=1",
        "init.redraw=alignment",
        "law.kind=norm-optimal",
    ]);
    let p = plan(&sets);
    let want = lanes_match_scalar(&p, &[3]);
    assert!(want.iter().flatten().all(|o| o.metrics().is_some()));
}

#[test]
fn bad_variation_and_alignment_keys_are_refused_with_exit_2() {
    let run = |extra: &[&str]| -> Vec<String> {
        let mut a = vec!["run".to_string(), "--preset".into(), "paper".into()];
        for s in extra {
            a.push("--set".into());
            a.push(s.to_string());
        }
        a
    };
    for (set, needle) in [
        ("plant.disturbance.rho=1", "plant.disturbance.rho"),
        ("plant.disturbance.rho=-0.1", "plant.disturbance.rho"),
        (
            "plant.disturbance.phase_sd=-1",
            "plant.disturbance.phase_sd",
        ),
        (
            "plant.disturbance.amplitude_sd=[0.1,-0.1]",
            "plant.disturbance.amplitude_sd",
        ),
        (
            "plant.disturbance.amplitude_sd=[0.1,nan]",
            "plant.disturbance.amplitude_sd",
        ),
        ("init.redraw=aligned", "init.redraw"),
    ] {
        let args = run(&[set]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&args, needle);
    }
    // Eq. 15 as printed compares with the next trial's start, unknown under alignment.
    let args = run(&["init.redraw=alignment"]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    refused(&args, "law.reference");
    // Without a rectifying term, or with another reference, it runs.
    for extra in [["law.rectify=none"], ["law.reference=desired"]] {
        let mut sets = vec!["init.redraw=alignment", "sim.arms=2", "sim.trials=2"];
        sets.extend(extra);
        plan(&sets);
    }
}

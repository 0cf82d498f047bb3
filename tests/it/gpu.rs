//! GPU engine vs the f64 CPU reference on the same sampled arms, and the GPU engine's own
//! invariances (chunk size, segment length, layout). Without an adapter these tests print that
//! they were skipped, unless `ILCSWEEP_REQUIRE_GPU=1` (CI), where they fail.

use std::sync::{Mutex, MutexGuard, OnceLock};

use ilcsweep::engine::compare::Deviation;
use ilcsweep::engine::cpu::CpuEngine;
use ilcsweep::engine::gpu::types::{command_bytes_per_arm, CommandLayout};
use ilcsweep::engine::gpu::GpuEngine;
use ilcsweep::engine::progress::Progress;
use ilcsweep::engine::{Engine, DEFAULT_BATCH_ARMS};
use ilcsweep::physics::rollout::TrialOutcome;
use ilcsweep::setup::plan::Plan;
use ilcsweep::setup::table;
use ilcsweep::study::runner::{self, RunResult};
use ilcsweep::study::verify;

/// The one GPU engine of this module (its tests take turns on it), or `None` when there is no
/// adapter and `ILCSWEEP_REQUIRE_GPU` is not set.
fn gpu(test: &str) -> Option<MutexGuard<'static, GpuEngine>> {
    static ENGINE: OnceLock<Option<Mutex<GpuEngine>>> = OnceLock::new();
    let e = ENGINE.get_or_init(|| match GpuEngine::new(None, false) {
        Ok(g) => Some(Mutex::new(g)),
        Err(err) => {
            if std::env::var("ILCSWEEP_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("ILCSWEEP_REQUIRE_GPU=1 but the GPU engine cannot start: {err}");
            }
            None
        }
    });
    match e {
        Some(m) => {
            let mut g = m.lock().unwrap_or_else(|p| p.into_inner());
            g.set_chunk_arms(None);
            g.set_segment_steps(None);
            let layout = ilcsweep::engine::gpu::command_layout(g.info());
            g.set_command_layout(layout);
            let per = ilcsweep::engine::gpu::default_arms_per_invocation();
            g.set_arms_per_invocation(per);
            Some(g)
        }
        None => {
            eprintln!(
                "{test}: skipped (no GPU adapter; set ILCSWEEP_REQUIRE_GPU=1 to fail instead)"
            );
            None
        }
    }
}

fn plan(sets: &[&str]) -> Plan {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let (cfg, _) = table::load(None, "paper", &sets).expect("config");
    Plan::new(cfg).expect("plan")
}

fn run(e: &mut dyn Engine, plan: &Plan) -> RunResult {
    runner::run_plan(e, plan, DEFAULT_BATCH_ARMS, &Progress::hidden()).expect("run")
}

fn deviation(g: &RunResult, c: &RunResult) -> Deviation {
    let mut d = Deviation::new(0.001);
    for (gr, cr) in g.records.iter().zip(&c.records) {
        assert_eq!(gr.arm, cr.arm);
        d.add(gr.arm, &gr.outcomes, &cr.outcomes);
    }
    d
}

/// Runs `sets` on both engines; returns the deviation and the CPU run.
fn both(g: &mut GpuEngine, sets: &[&str]) -> (Deviation, RunResult) {
    let p = plan(sets);
    let gr = run(g, &p);
    let cr = run(&mut CpuEngine::default(), &p);
    assert_eq!(gr.records.len() as u64, p.arms);
    (deviation(&gr, &cr), cr)
}

/// Every arm's trial outcomes, for bitwise comparisons of two GPU runs.
fn outcomes(r: &RunResult) -> Vec<Vec<TrialOutcome>> {
    r.records.iter().map(|a| a.outcomes.clone()).collect()
}

fn diverged(r: &RunResult) -> usize {
    r.records
        .iter()
        .flat_map(|a| &a.outcomes)
        .filter(|o| matches!(o, TrialOutcome::Diverged))
        .count()
}

/// Asserts GPU ≈ CPU within the tolerances of `engine::compare` and that something finished.
fn assert_agree(g: &mut GpuEngine, name: &str, sets: &[&str]) -> RunResult {
    let (d, cr) = both(g, sets);
    assert!(d.ok(), "{name}: GPU differs from CPU\n{}", d.table());
    assert!(
        d.trials_compared > 0,
        "{name}: every trial diverged on both"
    );
    cr
}

#[test]
fn paper_preset_agrees() {
    let Some(mut g) = gpu("paper_preset_agrees") else {
        return;
    };
    assert_agree(&mut g, "paper", &["sim.arms=16", "sim.trials=3"]);
}

#[test]
fn mismatch_disturbance_noise_agree() {
    let Some(mut g) = gpu("mismatch_disturbance_noise_agree") else {
        return;
    };
    let base = ["sim.arms=24", "sim.trials=3", "sim.t_end=2"];
    let cases: &[(&str, &[&str])] = &[
        ("mismatch", &["plant.mismatch=0.2", "nominal.m2=1.1"]),
        (
            "constant disturbance",
            &["plant.disturbance.constant=[0.5,-0.3]"],
        ),
        (
            "sine disturbance",
            &[
                "plant.disturbance.amplitude=[1.0,0.5]",
                "plant.disturbance.omega=5",
                "plant.disturbance.phase=0.3",
            ],
        ),
        ("noise", &["plant.noise_q=0.001", "plant.noise_qd=0.01"]),
        (
            "all at once",
            &[
                "plant.mismatch=0.1",
                "plant.disturbance.constant=[0.2,0.1]",
                "plant.disturbance.amplitude=[0.3,0.3]",
                "plant.noise_q=0.0005",
                "plant.noise_qd=0.005",
                "controller.ua_hat=[0.1,0.05]",
            ],
        ),
        (
            "disturbance varying between trials",
            &[
                "plant.disturbance.amplitude=[0.5,0.3]",
                "plant.disturbance.amplitude_sd=[0.3,0.2]",
                "plant.disturbance.phase_sd=0.5",
                "plant.disturbance.rho=0.7",
                "plant.disturbance.omega=4",
            ],
        ),
        (
            "a varying disturbance switching on the sine",
            &["plant.disturbance.amplitude_sd=[0.5,0.5]"],
        ),
        (
            "alignment",
            &["init.redraw=alignment", "law.reference=previous"],
        ),
        (
            "alignment, desired reference, noise",
            &[
                "init.redraw=alignment",
                "law.reference=desired",
                "plant.noise_q=0.0005",
            ],
        ),
    ];
    for (name, extra) in cases {
        let mut sets: Vec<&str> = base.to_vec();
        sets.extend_from_slice(extra);
        assert_agree(&mut g, name, &sets);
    }
}

#[test]
fn direct_controller_agrees_and_divergence_flags_match() {
    let Some(mut g) = gpu("direct_controller_agrees_and_divergence_flags_match") else {
        return;
    };
    let stable = assert_agree(
        &mut g,
        "direct, small gains",
        &[
            "sim.arms=16",
            "sim.trials=3",
            "sim.t_end=2",
            "controller.kind=direct",
            "sim.substeps=2",
            "law.gamma_p=[20,20]",
            "law.gamma_d=[20,20]",
        ],
    );
    assert_eq!(
        diverged(&stable),
        0,
        "the direct comparison config diverged"
    );
    // Γ = 200 without the U-model diverges by the second trial (MODEL.md §3); both engines
    // must say so for the same (arm, trial). Its feedback is unstable (κ Γd dt ≈ 3.6 ≥ 2), so
    // rounding differences grow until the states leave the bound: the metrics are not compared,
    // and the bound is 1e4 so that the crossing is not within rounding of the horizon's end.
    let (d, cr) = both(
        &mut g,
        &[
            "sim.arms=32",
            "sim.trials=3",
            "sim.t_end=2",
            "controller.kind=direct",
            "sim.substeps=4",
            "sim.divergence_bound=1e4",
        ],
    );
    assert!(
        diverged(&cr) > 0,
        "expected the Γ = 200 direct config to diverge"
    );
    assert!(
        d.flag_mismatch.is_empty(),
        "divergence flags disagree: {:?}",
        d.flag_mismatch
    );
}

#[test]
fn every_law_reading_agrees() {
    let Some(mut g) = gpu("every_law_reading_agrees") else {
        return;
    };
    // The previous-trial law with Γ = 200 (or 20) is unstable (MODEL.md §3): its error grows
    // by orders of magnitude per trial, and so does any rounding difference, so it is compared
    // at Γ = 5, where it is not.
    for (kind, gain) in [("current", 200), ("previous", 5)] {
        for rectify in ["shrinking", "fixed", "none"] {
            for reference in ["next", "previous", "desired"] {
                for keep in ["true", "false"] {
                    let sets = [
                        "sim.arms=6".to_string(),
                        "sim.trials=3".to_string(),
                        "sim.t_end=1".to_string(),
                        format!("law.gamma_p=[{gain},{gain}]"),
                        format!("law.gamma_d=[{gain},{gain}]"),
                        format!("law.kind={kind}"),
                        format!("law.rectify={rectify}"),
                        format!("law.reference={reference}"),
                        format!("law.keep_rectify={keep}"),
                    ];
                    let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
                    let (d, _) = both(&mut g, &sets);
                    assert!(d.ok(), "{sets:?}: GPU differs from CPU\n{}", d.table());
                }
            }
        }
    }
}

#[test]
fn results_do_not_depend_on_chunk_segment_layout_or_pairing() {
    let Some(mut g) = gpu("results_do_not_depend_on_chunk_segment_layout_or_pairing") else {
        return;
    };
    // 37 arms: not a multiple of the workgroup size; noise and a sine disturbance on, so every
    // code path runs.
    let p = plan(&[
        "sim.arms=37",
        "sim.trials=2",
        "sim.t_end=1",
        "plant.noise_q=0.001",
        "plant.disturbance.amplitude=[0.2,0.1]",
        "plant.mismatch=0.1",
    ]);
    let reference = run(&mut *g, &p);
    let want = outcomes(&reference);
    for chunk in [1000, 64, 10, 1] {
        g.set_chunk_arms(Some(chunk));
        assert_eq!(outcomes(&run(&mut *g, &p)), want, "chunk {chunk}");
    }
    g.set_chunk_arms(Some(16));
    for seg in [1, 7, 333] {
        g.set_segment_steps(Some(seg));
        assert_eq!(outcomes(&run(&mut *g, &p)), want, "segment {seg}");
    }
    g.set_segment_steps(None);
    for layout in [CommandLayout::StepMajor, CommandLayout::ArmMajor] {
        g.set_command_layout(layout);
        assert_eq!(outcomes(&run(&mut *g, &p)), want, "{layout:?}");
    }
    // Two arms per invocation is another pipeline (PAIR), compiled differently (a compiler may
    // contract or order its arithmetic otherwise): it must agree within the tolerances, not
    // bit for bit. Within one pipeline, the chunk size must not change a bit.
    g.set_arms_per_invocation(2);
    let pair_want = outcomes(&run(&mut *g, &p));
    let mut d = Deviation::new(p.sim.dt);
    for (a, (x, y)) in pair_want.iter().zip(&want).enumerate() {
        d.add(a as u64, x, y);
    }
    assert!(d.ok(), "two arms per invocation\n{}", d.table());
    for chunk in [37, 8, 1] {
        g.set_chunk_arms(Some(chunk));
        assert_eq!(
            outcomes(&run(&mut *g, &p)),
            pair_want,
            "2 arms per invocation, chunk {chunk}"
        );
    }
    // And the GPU is not trivially equal to itself because it does nothing: it agrees with CPU.
    let c = run(&mut CpuEngine::default(), &p);
    let d = deviation(&reference, &c);
    assert!(d.ok(), "{}", d.table());
}

/// The shader runs two control steps per iteration and per stored element: an odd number of
/// steps leaves the last element half used and the last segment one step short.
#[test]
fn odd_step_counts_agree_and_do_not_depend_on_segments() {
    let Some(mut g) = gpu("odd_step_counts_agree_and_do_not_depend_on_segments") else {
        return;
    };
    // S = 999 (and 3 below): t_end / dt is whole but odd.
    let sets = ["sim.arms=5", "sim.trials=3", "sim.t_end=0.999"];
    assert_agree(&mut g, "S = 999", &sets);
    let gpu_want = outcomes(&run(&mut *g, &plan(&sets)));
    for seg in [2, 6, 998] {
        g.set_segment_steps(Some(seg));
        assert_eq!(
            outcomes(&run(&mut *g, &plan(&sets))),
            gpu_want,
            "segment {seg}"
        );
    }
    g.set_segment_steps(None);
    assert_agree(
        &mut g,
        "S = 3",
        &[
            "sim.arms=3",
            "sim.trials=2",
            "sim.t_end=0.003",
            "law.h=0.002",
        ],
    );
}

/// `bench`'s GPU buffer bytes are those of every chunk of the arms in flight, not one chunk's.
#[test]
fn gpu_buffer_bytes_count_every_chunk_in_flight() {
    let Some(mut g) = gpu("gpu_buffer_bytes_count_every_chunk_in_flight") else {
        return;
    };
    let p = plan(&["sim.arms=50", "sim.trials=1", "sim.t_end=0.5"]);
    g.set_chunk_arms(Some(16));
    let jobs: Vec<_> = (0..p.arms).map(|i| p.job(i)).collect();
    g.run_batch(&p.sim, &jobs, &Progress::hidden())
        .expect("run");
    let n = g.arms_in_flight(p.sim.steps, false).min(p.arms);
    let held =
        n.div_ceil(16) * 16 * ilcsweep::engine::gpu::device_bytes_per_arm(p.sim.steps, false);
    let bytes = g.gpu_buffer_bytes().expect("a GPU engine holds buffers");
    // The chunks' buffers, plus the uniforms (a few dozen bytes per chunk).
    assert!(
        bytes >= held && bytes <= held + 64 * n.div_ceil(16) + 64,
        "{bytes} bytes reported, {held} held by {n} arms in chunks of 16"
    );
}

#[test]
fn stored_command_larger_than_one_binding() {
    let Some(mut g) = gpu("stored_command_larger_than_one_binding") else {
        return;
    };
    // 2,000 arms × S = 10,000 steps × 8 bytes = 160 MB: more than a 128 MiB binding.
    let p = plan(&["sim.arms=2000", "sim.trials=1"]);
    let per_chunk = g.max_chunk_arms(p.sim.steps).expect("fits");
    let bind = g.limits().max_storage_buffer_binding_size;
    assert_eq!(command_bytes_per_arm(p.sim.steps), 80_000);
    assert!(
        per_chunk * command_bytes_per_arm(p.sim.steps) <= bind,
        "chunk sizing"
    );
    if bind < 160_000_000 {
        assert!(
            per_chunk < 2000,
            "expected several chunks, got {per_chunk} arms per chunk"
        );
    }
    let r = run(&mut *g, &p);
    assert_eq!(r.records.len(), 2000);
    let v = verify::verify_sample(&*g, &p, &r.records, 6).expect("verify");
    assert_eq!(v["arms"], 6, "{v}");
    assert_eq!(v["within_tolerance"], true, "{v}");
    // The arms of the last chunk ran too (not left at zero).
    let last = r.records.last().unwrap().outcomes[0].metrics().copied();
    assert!(last.is_some_and(|m| m.sup[0] > 0.0), "{last:?}");
}

#[test]
fn verify_sample_reports_and_picks_spread_arms() {
    assert_eq!(verify::sample_arms(100, 5), vec![0, 24, 49, 74, 99]);
    assert_eq!(verify::sample_arms(3, 8), vec![0, 1, 2]);
    assert!(verify::sample_arms(10, 0).is_empty());
    let Some(g) = gpu("verify_sample_reports_and_picks_spread_arms") else {
        return;
    };
    drop(g);
    let p = plan(&["sim.arms=20", "sim.trials=2", "sim.t_end=1"]);
    let mut g = gpu("verify").unwrap();
    let r = run(&mut *g, &p);
    let v = verify::verify_sample(&*g, &p, &r.records, 4).unwrap();
    assert_eq!(v["sampled_arms"], serde_json::json!([0, 6, 12, 19]));
    assert_eq!(v["within_tolerance"], true, "{v}");
    assert!(v["max_abs"]["sup1"].as_f64().unwrap() < 1e-3, "{v}");
}

/// Few arms make long segments: llvmpipe stops a shader loop after 65,535 iterations counted
/// over nested loops, so a segment of a whole long trial (or of many RK4 substeps) would end
/// early and silently. The engine caps segments (`max_segment_steps`); these must agree.
#[test]
fn long_trials_and_many_substeps_with_few_arms_agree() {
    let Some(mut g) = gpu("long_trials_and_many_substeps_with_few_arms_agree") else {
        return;
    };
    assert_agree(
        &mut g,
        "S = 30000, 3 arms",
        &["sim.arms=3", "sim.trials=1", "sim.t_end=30"],
    );
    assert_agree(
        &mut g,
        "direct, 4 substeps, 3 arms",
        &[
            "sim.arms=3",
            "sim.trials=2",
            "controller.kind=direct",
            "sim.substeps=4",
            "law.gamma_p=[20, 20]",
            "law.gamma_d=[20, 20]",
        ],
    );
}

/// `law.pulse = "averaged"` (`rectify_mean` in the shader and in Rust): GPU against the f64
/// CPU engine under the shrinking and fixed windows, both kept and not, at 1 ms and 0.25 ms,
/// and with h = 2 ms so that the window is shorter than the control period from trial 3. The
/// comparison can tell the readings apart: the GPU's averaged run against the CPU's sampled
/// one is beyond tolerance.
#[test]
fn averaged_pulse_agrees() {
    let Some(mut g) = gpu("averaged_pulse_agrees") else {
        return;
    };
    let cases: &[&[&str]] = &[
        &["law.rectify=shrinking"],
        &["law.rectify=shrinking", "law.keep_rectify=false"],
        &["law.rectify=shrinking", "law.reference=desired"],
        &["law.rectify=fixed"],
        &["law.rectify=shrinking", "sim.dt=0.00025"],
        &["law.rectify=shrinking", "law.h=0.002"],
    ];
    for extra in cases {
        let mut sets = vec![
            "sim.arms=8",
            "sim.trials=5",
            "sim.t_end=1",
            "law.pulse=averaged",
        ];
        sets.extend_from_slice(extra);
        assert_agree(&mut g, &format!("averaged {extra:?}"), &sets);
    }
    let sets = ["sim.arms=8", "sim.trials=5", "sim.t_end=1", "law.h=0.002"];
    let averaged: Vec<&str> = sets.iter().copied().chain(["law.pulse=averaged"]).collect();
    let gr = run(&mut *g, &plan(&averaged));
    let cr = run(&mut CpuEngine::default(), &plan(&sets));
    assert!(
        !deviation(&gr, &cr).ok(),
        "the GPU's averaged pulse is within tolerance of the CPU's sampled one: the test cannot see the reading"
    );
}

/// The classical laws (`law.kind = "pd"`, `"gradient"`, `"inverse"`, `"norm-optimal"`): the
/// GPU's between-trial update (`shaders/learn.wgsl`) against the f64 CPU engines'
/// (`physics::ilc`), with both Q-filters, noise and mismatch, several feedback gains (so that
/// norm-optimal has several table pairs) and chunks smaller than the batch; and the GPU result
/// does not depend on the chunk size or the command layout.
#[test]
fn classical_laws_agree() {
    let Some(mut g) = gpu("classical_laws_agree") else {
        return;
    };
    for law in crate::ilc::LAWS {
        for q in ["zero-phase", "first-order"] {
            let sets = [
                "sim.arms=19".to_string(),
                "sim.trials=4".to_string(),
                "sim.t_end=1".to_string(),
                "init.redraw=jitter".to_string(),
                // Near the desired start, where every law converges (from the paper's U[0, 1)
                // states the inverse law diverges, and rounding differences grow with it).
                "init.kind=box".to_string(),
                "init.half_width=0.02".to_string(),
                "plant.mismatch=0.1".to_string(),
                "plant.noise_q=0.0002".to_string(),
                format!("law.kind={law}"),
                format!("ilc.q_filter={q}"),
            ];
            let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
            assert_agree(&mut g, &format!("{law}, {q}"), &sets);
        }
        // One batch whose arms have different feedback gains (as a sweep over Γ runs them):
        // norm-optimal then shares one table pair per distinct gain pair.
        let mixed: Vec<_> = ["[200,200]", "[150,250]", "[200,200]", "[90,40]"]
            .iter()
            .flat_map(|gain| {
                let p = plan(&[
                    "sim.arms=5",
                    "sim.trials=3",
                    "sim.t_end=0.5",
                    "init.kind=box",
                    "init.half_width=0.02",
                    &format!("law.gamma_p={gain}"),
                    &format!("law.kind={law}"),
                ]);
                (0..5).map(move |a| p.job(a))
            })
            .collect();
        let sim = plan(&["sim.trials=3", "sim.t_end=0.5", &format!("law.kind={law}")]).sim;
        let go = g.run_batch(&sim, &mixed, &Progress::hidden()).unwrap();
        let co = CpuEngine::default()
            .run_batch(&sim, &mixed, &Progress::hidden())
            .unwrap();
        let mut d = Deviation::new(0.001);
        for (a, (x, y)) in go.iter().zip(&co).enumerate() {
            d.add(a as u64, x, y);
        }
        assert!(
            d.ok() && d.trials_compared > 0,
            "{law}, mixed gains\n{}",
            d.table()
        );
        let p = plan(&[
            "sim.arms=21",
            "sim.trials=3",
            "sim.t_end=0.5",
            "init.redraw=once",
            &format!("law.kind={law}"),
        ]);
        let want = outcomes(&run(&mut *g, &p));
        for chunk in [8, 1] {
            g.set_chunk_arms(Some(chunk));
            assert_eq!(outcomes(&run(&mut *g, &p)), want, "{law}: chunk {chunk}");
        }
        g.set_chunk_arms(None);
        for layout in [CommandLayout::StepMajor, CommandLayout::ArmMajor] {
            g.set_command_layout(layout);
            assert_eq!(outcomes(&run(&mut *g, &p)), want, "{law}: {layout:?}");
        }
    }
}

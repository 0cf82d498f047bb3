//! The GPU engine on the adapter, where things go wrong: the shader's Philox, Box–Muller and
//! `sin_cos` against their Rust twins (probes on the device), NaN and Inf injected into the
//! shader's inputs (reported as diverged, never as tracking), the arms in flight halved after an
//! allocation failure (results unchanged, a one-line error below the floor), a GPU failure
//! under `--backend auto` (the rest on the CPU, recorded), horizons beyond f32 time, and results
//! that do not depend on how batches reuse the engine's buffers.
//!
//! Without an adapter these tests print that they were skipped, unless `ILCSWEEP_REQUIRE_GPU=1`.

use std::sync::{Mutex, MutexGuard, OnceLock};

use ilcsweep::engine::compare::Deviation;
use ilcsweep::engine::cpu::CpuEngine;
use ilcsweep::engine::gpu::{GpuEngine, Probe};
use ilcsweep::engine::progress::Progress;
use ilcsweep::engine::{ArmOutcomes, Engine, EngineKind};
use ilcsweep::physics::noise::{gauss_pair, philox4x32_10};
use ilcsweep::physics::rollout::TrialOutcome;
use ilcsweep::physics::trig::{sin_cos, Fused, SIN_COS_ERR};
use ilcsweep::setup::plan::{ArmJob, Plan};
use ilcsweep::setup::table;

fn required() -> bool {
    std::env::var("ILCSWEEP_REQUIRE_GPU").as_deref() == Ok("1")
}

/// The one GPU engine of this module (its tests take turns), reset to its defaults.
fn gpu(test: &str) -> Option<MutexGuard<'static, GpuEngine>> {
    static ENGINE: OnceLock<Option<Mutex<GpuEngine>>> = OnceLock::new();
    let e = ENGINE.get_or_init(|| match GpuEngine::new(None, false) {
        Ok(g) => Some(Mutex::new(g)),
        Err(err) if required() => panic!("ILCSWEEP_REQUIRE_GPU=1 but no GPU engine: {err}"),
        Err(_) => None,
    });
    let Some(m) = e else {
        eprintln!("{test}: skipped (no GPU adapter; set ILCSWEEP_REQUIRE_GPU=1 to fail instead)");
        return None;
    };
    let mut g = m.lock().unwrap_or_else(|p| p.into_inner());
    g.set_chunk_arms(None);
    g.set_segment_steps(None);
    g.set_alloc_limit(None);
    g.set_fail_after(None);
    g.set_arms_in_flight(16_384);
    Some(g)
}

fn plan(sets: &[&str]) -> Plan {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let (cfg, _) = table::load(None, "paper", &sets).expect("config");
    Plan::new(cfg).expect("plan")
}

fn jobs(p: &Plan) -> Vec<ArmJob> {
    (0..p.arms).map(|a| p.job(a)).collect()
}

fn run(e: &mut dyn Engine, p: &Plan, jobs: &[ArmJob]) -> Vec<ArmOutcomes> {
    e.run_batch(&p.sim, jobs, &Progress::hidden()).expect("run")
}

fn deviation(p: &Plan, jobs: &[ArmJob], g: &[ArmOutcomes], c: &[ArmOutcomes]) -> Deviation {
    let mut d = Deviation::new(p.sim.dt);
    for ((j, go), co) in jobs.iter().zip(g).zip(c) {
        d.add(j.sample, go, co);
    }
    d
}

#[test]
fn shader_philox_is_bit_identical_to_the_host() {
    let Some(g) = gpu("shader_philox_is_bit_identical_to_the_host") else {
        return;
    };
    // Random123's known answers and 10,000 counters/keys from a simple LCG.
    let mut items: Vec<([u32; 4], [u32; 2])> = vec![
        ([0; 4], [0; 2]),
        ([u32::MAX; 4], [u32::MAX; 2]),
        (
            [0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344],
            [0xa4093822, 0x299f31d0],
        ),
    ];
    let mut x = 12345u32;
    let mut next = || {
        x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        x
    };
    for _ in 0..10_000 {
        items.push(([next(), next(), next(), next()], [next(), next()]));
    }
    let input: Vec<u32> = items
        .iter()
        .flat_map(|(c, k)| c.iter().chain(k).copied())
        .collect();
    let out = g.probe(Probe::Philox, &input).expect("probe");
    for (i, (c, k)) in items.iter().enumerate() {
        assert_eq!(&out[4 * i..4 * i + 4], &philox4x32_10(*c, *k), "item {i}");
    }
    assert_eq!(
        &out[0..4],
        &[0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8]
    );
}

#[test]
fn shader_gauss_and_sin_cos_match_the_host_within_their_bounds() {
    let Some(g) = gpu("shader_gauss_and_sin_cos_match_the_host_within_their_bounds") else {
        return;
    };
    // Box–Muller at the ends of u1's range (u1 = 1 and just below: log near 1) and inside.
    let mut words: Vec<u32> = Vec::new();
    for a in [
        u32::MAX,
        u32::MAX - 256,
        u32::MAX - 2048,
        0,
        1 << 31,
        0x1234_5678,
    ] {
        for b in [0u32, 1 << 30, u32::MAX] {
            words.extend([a, b]);
        }
    }
    let out = g.probe(Probe::Gauss, &words).expect("probe");
    for (i, pair) in words.chunks(2).enumerate() {
        let (x, y) = (f32::from_bits(out[2 * i]), f32::from_bits(out[2 * i + 1]));
        let (ex, ey) = gauss_pair::<f64>(pair[0], pair[1]);
        assert!(x.is_finite() && y.is_finite(), "{pair:x?}: {x} {y}");
        // log of u1 near 1 may be off by 2^-21 absolute in WGSL: the radius by up to 1e-3.
        let tol = 2e-3 + 1e-5 * ex.abs().max(ey.abs());
        assert!(
            (x as f64 - ex).abs() <= tol && (y as f64 - ey).abs() <= tol,
            "{pair:x?}"
        );
    }
    // sin_cos on the device within the documented bound, and close to the host's twin.
    let xs: Vec<f32> = (0..20_000)
        .map(|i| (i as f32 - 10_000.0) * 0.004_1)
        .collect();
    let bits: Vec<u32> = xs.iter().map(|x| x.to_bits()).collect();
    let out = g.probe(Probe::SinCos, &bits).expect("probe");
    for (i, &x) in xs.iter().enumerate() {
        let (s, c) = (f32::from_bits(out[2 * i]), f32::from_bits(out[2 * i + 1]));
        let (es, ec) = (x as f64).sin_cos();
        let err = (s as f64 - es).abs().max((c as f64 - ec).abs());
        assert!(
            err <= SIN_COS_ERR as f64,
            "x = {x}: ({s}, {c}), error {err:e}"
        );
        let (hs, hc) = sin_cos::<Fused>(x);
        assert!(
            (s - hs).abs() <= 2.4e-7 && (c - hc).abs() <= 2.4e-7,
            "x = {x}"
        );
    }
}

#[test]
fn nan_and_inf_in_the_inputs_are_reported_as_diverged() {
    let Some(mut g) = gpu("nan_and_inf_in_the_inputs_are_reported_as_diverged") else {
        return;
    };
    let p = plan(&[
        "sim.arms=12",
        "sim.trials=2",
        "sim.t_end=0.5",
        "plant.noise_q=0.001",
        "plant.disturbance.amplitude=[0.2,0.1]",
    ]);
    let mut js = jobs(&p);
    let (nan, inf) = (f64::NAN, f64::INFINITY);
    js[1].setup.plant.m1 = nan;
    js[2].inputs[0].x0[0] = nan;
    js[3].setup.noise_q = inf;
    js[4].setup.noise_qd = nan;
    js[5].setup.dist.amplitude[0] = inf;
    js[6].inputs[0].rect[1] = nan;
    js[7].setup.gamma_p[0] = inf;
    js[8].setup.traj.amplitude[1] = nan;
    js[9].inputs[0].x0[3] = -inf;
    let injected = [1usize, 2, 3, 4, 5, 6, 7, 8, 9];
    let go = run(&mut *g, &p, &js);
    let co = run(&mut CpuEngine::default(), &p, &js);
    for &i in &injected {
        assert!(
            go[i].iter().all(|o| matches!(o, TrialOutcome::Diverged)),
            "arm {i}: GPU reports {:?}",
            go[i]
        );
        assert!(
            co[i].iter().all(|o| matches!(o, TrialOutcome::Diverged)),
            "arm {i}: CPU"
        );
    }
    // The clean arms of the same batch still track, and agree with the CPU.
    let clean: Vec<usize> = (0..js.len()).filter(|i| !injected.contains(i)).collect();
    let pick = |o: &[ArmOutcomes]| clean.iter().map(|&i| o[i].clone()).collect::<Vec<_>>();
    let cj: Vec<ArmJob> = clean.iter().map(|&i| js[i].clone()).collect();
    let d = deviation(&p, &cj, &pick(&go), &pick(&co));
    assert!(
        d.ok() && d.trials_compared == 2 * clean.len() as u64,
        "{}",
        d.table()
    );
}

#[test]
fn allocation_failure_halves_arms_in_flight_and_fails_below_the_floor() {
    let Some(mut g) = gpu("allocation_failure_halves_arms_in_flight_and_fails_below_the_floor")
    else {
        return;
    };
    let p = plan(&["sim.arms=300", "sim.trials=2", "sim.t_end=0.2"]);
    let js = jobs(&p);
    let want = run(&mut *g, &p, &js);
    // A device with room for 100 arms: the group of 300 halves to 150, then 75 arms in flight
    // (four groups), with the same results bit for bit; the halving is kept for later batches.
    let per_arm = ilcsweep::engine::gpu::device_bytes_per_arm(p.sim.steps, false);
    g.set_alloc_limit(Some(100 * per_arm));
    assert_eq!(run(&mut *g, &p, &js), want);
    assert_eq!(g.preferred_chunk(), 75);
    assert_eq!(run(&mut *g, &p, &js), want);
    // Room for 10 arms: below the floor of 64, one line naming it.
    g.set_arms_in_flight(16_384);
    g.set_alloc_limit(Some(10 * per_arm));
    let err = g
        .run_batch(&p.sim, &js, &Progress::hidden())
        .unwrap_err()
        .to_string();
    assert!(err.contains("floor of 64") && !err.contains('\n'), "{err}");
}

#[test]
fn results_do_not_depend_on_batches_reusing_the_buffers() {
    let Some(mut g) = gpu("results_do_not_depend_on_batches_reusing_the_buffers") else {
        return;
    };
    let p = plan(&[
        "sim.arms=50",
        "sim.trials=3",
        "sim.t_end=0.3",
        "plant.noise_q=0.001",
    ]);
    let js = jobs(&p);
    let want = run(&mut *g, &p, &js);
    // Batches of 7 and 20 arms on the same (reused) buffers, each stamped and checked.
    for batch in [7, 20, 50] {
        let got: Vec<ArmOutcomes> = js.chunks(batch).flat_map(|b| run(&mut *g, &p, b)).collect();
        assert_eq!(got, want, "batches of {batch}");
    }
    // And a shorter horizon in between (new buffers), then back.
    let q = plan(&["sim.arms=5", "sim.trials=1", "sim.t_end=0.16"]);
    run(&mut *g, &q, &jobs(&q));
    assert_eq!(run(&mut *g, &p, &js), want);
}

#[test]
fn horizons_beyond_f32_time_are_refused_in_one_line() {
    let Some(mut g) = gpu("horizons_beyond_f32_time_are_refused_in_one_line") else {
        return;
    };
    let p = plan(&["sim.arms=1", "sim.trials=1", "sim.t_end=0.2"]);
    let mut sim = p.sim;
    sim.steps = (1 << 24) + 2;
    let err = g
        .run_batch(&sim, &jobs(&p), &Progress::hidden())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("sim.t_end / sim.dt") && err.contains("2^24"),
        "{err}"
    );
}

#[test]
fn a_gpu_failure_under_auto_finishes_on_the_cpu_and_records_where() {
    let Some(g) = gpu("a_gpu_failure_under_auto_finishes_on_the_cpu_and_records_where") else {
        return;
    };
    drop(g);
    let mut auto = GpuEngine::new(None, true).expect("second engine");
    let p = plan(&["sim.arms=25", "sim.trials=2", "sim.t_end=0.3"]);
    let js = jobs(&p);
    auto.set_fail_after(Some(10));
    let mut out = run(&mut auto, &p, &js[..10]);
    assert_eq!(auto.backend(), EngineKind::Gpu);
    out.extend(run(&mut auto, &p, &js[10..20]));
    out.extend(run(&mut auto, &p, &js[20..]));
    assert_eq!(auto.backend(), EngineKind::GpuThenCpu);
    assert_eq!(auto.arms_on_cpu(), vec![(10, 25)]);
    let info = auto.adapter_info().unwrap();
    assert_eq!(info["ran_on_cpu"], serde_json::json!([[10, 25]]), "{info}");
    assert_eq!(info["arms_on_gpu"], 10, "{info}");
    assert!(auto.note().unwrap().contains("failed after 10 arms"));
    let cpu = run(&mut CpuEngine::default(), &p, &js);
    let d = deviation(&p, &js, &out, &cpu);
    assert!(d.ok(), "{}", d.table());
    // Without the fallback (`--backend gpu`) the same failure is an error, one line.
    let mut strict = GpuEngine::new(None, false).expect("third engine");
    strict.set_fail_after(Some(0));
    let err = strict
        .run_batch(&p.sim, &js, &Progress::hidden())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("injected failure") && !err.contains('\n'),
        "{err}"
    );
}

#[test]
fn long_noisy_trials_with_few_arms_agree() {
    // Few arms make long segments (up to llvmpipe's loop cap on a CPU adapter); the noise
    // generator must not add loop iterations that the cap does not count.
    let Some(mut g) = gpu("long_noisy_trials_with_few_arms_agree") else {
        return;
    };
    let p = plan(&[
        "sim.arms=3",
        "sim.trials=1",
        "sim.t_end=30",
        "plant.noise_q=0.001",
    ]);
    let js = jobs(&p);
    let go = run(&mut *g, &p, &js);
    let co = run(&mut CpuEngine::default(), &p, &js);
    let d = deviation(&p, &js, &go, &co);
    assert!(d.ok() && d.trials_compared == 3, "{}", d.table());
}

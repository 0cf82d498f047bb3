//! Throughput of the two f64 CPU engines on the paper preset, in arm-steps/s (criterion
//! reports it as elements/s), so that a regression of either shows:
//! - `rollout-step`: one thread, 16 arms (two blocks of the lane engine on AVX-512 or AVX2),
//!   one trial of 200 control steps: the cost of a rollout step, scalar (`cpu-scalar`) and in
//!   lanes (`cpu`);
//! - `cpu-engine-paper`: the whole engine, 10 trials of 10,000 steps, on 1 and all threads.
//!
//! Speed targets are checked by `ilcsweep bench`, not here. Run: `cargo bench --bench cpu`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};

use ilcsweep::engine::cpu::CpuEngine;
use ilcsweep::engine::lanes::LaneEngine;
use ilcsweep::engine::progress::Progress;
use ilcsweep::engine::Engine;
use ilcsweep::setup::plan::Plan;
use ilcsweep::setup::table;

fn paper_plan(arms: u64, extra: &[&str]) -> Plan {
    let mut sets = vec![format!("sim.arms={arms}")];
    sets.extend(extra.iter().map(|s| s.to_string()));
    let (cfg, _) = table::load(None, "paper", &sets).expect("paper preset");
    Plan::new(cfg).expect("valid plan")
}

/// A CPU engine by its `--backend` name.
type MakeEngine = fn() -> Box<dyn Engine + Send>;

fn engines() -> [(&'static str, MakeEngine); 2] {
    [
        ("cpu-scalar", || Box::new(CpuEngine::default())),
        ("cpu", || Box::new(LaneEngine::default())),
    ]
}

fn rollout_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("rollout-step");
    let arms = 16;
    let plan = paper_plan(arms, &["sim.trials=1", "sim.t_end=0.2", "law.h=0.05"]);
    let jobs: Vec<_> = (0..arms).map(|i| plan.job(i)).collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    g.throughput(Throughput::Elements(arms * plan.sim.steps as u64));
    for (name, make) in engines() {
        let mut e = make();
        g.bench_function(format!("{name}-16-arms-1-thread"), |b| {
            b.iter(|| pool.install(|| e.run_batch(&plan.sim, &jobs, &Progress::hidden()).unwrap()))
        });
    }
    g.finish();
}

fn whole_engine(c: &mut Criterion) {
    let mut g = c.benchmark_group("cpu-engine-paper");
    g.sample_size(10);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    for t in [1, threads] {
        let arms = 16 * t as u64;
        let plan = paper_plan(arms, &[]);
        let jobs: Vec<_> = (0..arms).map(|i| plan.job(i)).collect();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap();
        g.throughput(Throughput::Elements(
            arms * plan.trials as u64 * plan.sim.steps as u64,
        ));
        for (name, make) in engines() {
            let mut e = make();
            g.bench_function(format!("{name}-{t}-threads-{arms}-arms"), |b| {
                b.iter(|| {
                    pool.install(|| e.run_batch(&plan.sim, &jobs, &Progress::hidden()).unwrap())
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, rollout_step, whole_engine);
criterion_main!(benches);

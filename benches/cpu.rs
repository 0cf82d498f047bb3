//! Throughput of the f64 CPU reference engine on the paper preset, in arm-steps/s
//! (criterion reports it as elements/s). Target (issue 2): ≥ 7e6 arm-steps/s per core,
//! scaling with threads. Run: `cargo bench --bench cpu`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};

use ilcsweep::engine::cpu::CpuEngine;
use ilcsweep::engine::progress::Progress;
use ilcsweep::engine::Engine;
use ilcsweep::setup::plan::Plan;
use ilcsweep::setup::table;

fn paper_plan(arms: u64) -> Plan {
    // The paper preset as it is (10 trials per arm, 10,000 steps per trial).
    let sets = vec![format!("sim.arms={arms}")];
    let (cfg, _) = table::load(None, "paper", &sets).expect("paper preset");
    Plan::new(cfg).expect("valid plan")
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("cpu-engine-paper");
    g.sample_size(10);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    for t in [1, threads] {
        let arms = 4 * t as u64;
        let plan = paper_plan(arms);
        let jobs: Vec<_> = (0..arms).map(|i| plan.job(i)).collect();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap();
        g.throughput(Throughput::Elements(
            arms * plan.trials as u64 * plan.sim.steps as u64,
        ));
        g.bench_function(format!("{t}-threads-{arms}-arms"), |b| {
            b.iter(|| {
                pool.install(|| {
                    let mut e = CpuEngine::default();
                    e.run_batch(&plan.sim, &jobs, &Progress::hidden()).unwrap()
                })
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

//! Throughput of the GPU engine on the paper preset (seeded arms, one trial), in arm-steps/s.
//! `cargo bench --bench gpu`; without an adapter it prints that it was skipped.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};

use ilcsweep::engine::gpu::GpuEngine;
use ilcsweep::engine::progress::Progress;
use ilcsweep::engine::Engine;
use ilcsweep::setup::plan::Plan;

fn bench(c: &mut Criterion) {
    let Ok(mut gpu) = GpuEngine::new(None, false) else {
        eprintln!("gpu bench: skipped (no GPU adapter)");
        return;
    };
    let mut g = c.benchmark_group("gpu_paper_1_trial");
    g.sample_size(10);
    for arms in [1024u64, 16_384] {
        let sets = vec![format!("sim.arms={arms}"), "sim.trials=1".to_string()];
        let (cfg, _) = ilcsweep::setup::table::load(None, "paper", &sets).unwrap();
        let plan = Plan::new(cfg).unwrap();
        let jobs: Vec<_> = (0..arms).map(|i| plan.job(i)).collect();
        g.throughput(Throughput::Elements(arms * plan.sim.steps as u64));
        g.bench_function(format!("{arms}_arms"), |b| {
            b.iter(|| {
                gpu.run_batch(&plan.sim, &jobs, &Progress::hidden())
                    .unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

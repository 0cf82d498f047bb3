//! A study as a list of work units in one global order, cut into chunks: what streaming,
//! resume and shards share (docs/streaming.md).
//!
//! A unit is one (point, arm) pair. Units run point after point in the order of the points'
//! batch groups ([`batch_groups`]: points that share their `SimParams` and trial count run in
//! one engine batch), arms in order within a point; a run is one point. Chunk `c` holds units
//! `c·C .. (c+1)·C` for the study's chunk size `C`. What a chunk produces depends only on
//! (seed, point, arm, trial): never on the chunk size, on which chunks ran before, or on the
//! engine's own batching.

use std::ops::Range;
use std::time::Instant;

use crate::engine::progress::Progress;
use crate::engine::ArmRecord;
use crate::engine::{Engine, DEFAULT_BATCH_ARMS};
use crate::setup::plan::{ArmJob, Plan};
use crate::study::points::{batch_groups, Point};

/// Default work units (arms) per committed chunk (`--chunk`). A chunk is what a study commits,
/// resumes and shards by, not an engine batch, but the CPU engines get one chunk per batch
/// (the GPU engine several), so the default is the CPU engine's default batch.
pub const DEFAULT_CHUNK_UNITS: u64 = DEFAULT_BATCH_ARMS;

/// The work units of a study.
#[derive(Clone, Debug)]
pub struct WorkList<'a> {
    /// Every point's plan, by point index.
    plans: Vec<&'a Plan>,
    /// Point indices in work order.
    order: Vec<usize>,
    /// Arms per point.
    arms: u64,
    /// Units per chunk.
    chunk: u64,
    /// The sample index of every point's first arm (a tune round adds arms after the earlier
    /// rounds'; 0 otherwise).
    first_arm: u64,
}

/// What one chunk produced.
#[derive(Clone, Debug)]
pub struct ChunkResult {
    pub index: u64,
    pub units: Range<u64>,
    /// (point, record) in unit order; `record.arm` is the arm within its point.
    pub records: Vec<(usize, ArmRecord)>,
    /// Seconds in the engine.
    pub engine_seconds: f64,
    /// Arm-steps simulated (diverged arms' skipped trials not counted).
    pub arm_steps: u64,
}

impl<'a> WorkList<'a> {
    /// The units of a run: its arms.
    pub fn run(plan: &'a Plan, chunk: u64) -> WorkList<'a> {
        WorkList {
            plans: vec![plan],
            order: vec![0],
            arms: plan.arms,
            chunk: chunk.max(1),
            first_arm: 0,
        }
    }

    /// The units of a sweep of `arms` arms per point, in the order of the batch groups.
    pub fn sweep(points: &'a [Point], arms: u64, chunk: u64) -> WorkList<'a> {
        WorkList {
            plans: points.iter().map(|p| &p.plan).collect(),
            order: batch_groups(points).into_iter().flatten().collect(),
            arms,
            chunk: chunk.max(1),
            first_arm: 0,
        }
    }

    /// The same units with every point's arms numbered from sample `first` on (arms
    /// `first .. first + arms`).
    pub fn from_arm(mut self, first: u64) -> WorkList<'a> {
        self.first_arm = first;
        self
    }

    pub fn units(&self) -> u64 {
        self.order.len() as u64 * self.arms
    }

    pub fn chunk_size(&self) -> u64 {
        self.chunk
    }

    pub fn chunks(&self) -> u64 {
        self.units().div_ceil(self.chunk)
    }

    /// The units of chunk `c`.
    pub fn chunk_units(&self, c: u64) -> Range<u64> {
        let start = (c * self.chunk).min(self.units());
        start..(start + self.chunk).min(self.units())
    }

    /// The (point, arm) of unit `u`.
    pub fn unit(&self, u: u64) -> (usize, u64) {
        (
            self.order[(u / self.arms) as usize],
            self.first_arm + u % self.arms,
        )
    }

    pub fn plan(&self, point: usize) -> &Plan {
        self.plans[point]
    }

    /// Arm-steps of unit `u` when no trial diverges (trials × steps of its point).
    pub fn unit_steps(&self, u: u64) -> u64 {
        let p = self.plan(self.unit(u).0);
        p.trials as u64 * p.sim.steps as u64
    }

    /// Arm-steps of chunk `c` when nothing diverges.
    pub fn chunk_steps(&self, c: u64) -> u64 {
        let r = self.chunk_units(c);
        // Whole points at a time: every arm of a point costs the same.
        let mut total = 0;
        let mut u = r.start;
        while u < r.end {
            let next = ((u / self.arms + 1) * self.arms).min(r.end);
            total += (next - u) * self.unit_steps(u);
            u = next;
        }
        total
    }

    /// The chunks of shard `i` of `n` (`i` from 1): a contiguous range, the shards balanced by
    /// arm-steps (chunk `c` goes to the shard its first arm-step falls in).
    pub fn shard_chunks(&self, i: u64, n: u64) -> Range<u64> {
        let steps: Vec<u128> = (0..self.chunks())
            .map(|c| self.chunk_steps(c) as u128)
            .collect();
        let total: u128 = steps.iter().sum::<u128>().max(1);
        let mut start = 0u128;
        let owners: Vec<u64> = steps
            .iter()
            .map(|s| {
                let o = ((start * n as u128 / total) as u64).min(n - 1) + 1;
                start += s;
                o
            })
            .collect();
        // Owners never decrease, so each shard's chunks are contiguous (maybe none).
        let lo = owners.partition_point(|&o| o < i) as u64;
        let hi = owners.partition_point(|&o| o <= i) as u64;
        lo..hi
    }

    /// Runs the consecutive chunks `cs` in as few engine batches as their points allow (an
    /// engine that wants more arms in flight than a chunk holds gets several chunks at once),
    /// and splits the results by chunk. The engine time and arm-steps are shared out by units
    /// (they are timings, not results).
    pub fn run_chunks(
        &self,
        engine: &mut dyn Engine,
        cs: Range<u64>,
        progress: &Progress,
    ) -> anyhow::Result<Vec<ChunkResult>> {
        use rayon::prelude::*;
        let units = self.chunk_units(cs.start).start..self.chunk_units(cs.end - 1).end;
        let mut records = Vec::with_capacity((units.end - units.start) as usize);
        let mut engine_seconds = 0.0;
        let done0 = progress.done();
        let mut u = units.start;
        while u < units.end {
            let plan = self.plan(self.unit(u).0);
            let mut end = u + 1;
            while end < units.end {
                let q = self.plan(self.unit(end).0);
                if q.sim != plan.sim || q.trials != plan.trials {
                    break;
                }
                end += 1;
            }
            let jobs: Vec<ArmJob> = (u..end)
                .into_par_iter()
                .map(|v| {
                    let (p, a) = self.unit(v);
                    self.plan(p).job(a)
                })
                .collect();
            let t0 = Instant::now();
            let outs = engine.run_batch(&plan.sim, &jobs, progress)?;
            engine_seconds += t0.elapsed().as_secs_f64();
            for (v, (job, outcomes)) in (u..end).zip(jobs.into_iter().zip(outs)) {
                let (p, arm) = self.unit(v);
                let x0 = job.inputs.iter().map(|t| t.x0).collect();
                records.push((p, ArmRecord { arm, x0, outcomes }));
            }
            u = end;
        }
        let steps = progress.done() - done0;
        let n = (units.end - units.start).max(1);
        let mut rest = records.into_iter();
        let mut out = Vec::new();
        let mut given = 0;
        for c in cs.clone() {
            let r = self.chunk_units(c);
            let k = r.end - r.start;
            let share = if c + 1 == cs.end {
                steps - given
            } else {
                steps * k / n
            };
            given += share;
            out.push(ChunkResult {
                index: c,
                units: r,
                records: rest.by_ref().take(k as usize).collect(),
                engine_seconds: engine_seconds * k as f64 / n as f64,
                arm_steps: share,
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::cpu::CpuEngine;
    use crate::setup::config::Config;
    use crate::study::grid::parse_grid_arg;
    use crate::study::points::build_points;
    use crate::study::verify::verify_on_cpu;

    #[test]
    fn batched_points_match_single_runs_and_verify_is_zero_on_cpu() {
        let mut c = Config::default();
        c.sim.t_end = 0.2;
        c.sim.trials = 2;
        let axes = vec![parse_grid_arg("gamma=100,200").unwrap()];
        let points = build_points(&c, &axes, 3).unwrap();
        assert_eq!(batch_groups(&points).len(), 1);
        let mut eng = CpuEngine::default();
        let w = WorkList::sweep(&points, 3, 2);
        let chunks = w
            .run_chunks(&mut eng, 0..w.chunks(), &Progress::hidden())
            .unwrap();
        let mut records: Vec<Vec<ArmRecord>> = vec![Vec::new(); points.len()];
        for (p, r) in chunks.into_iter().flat_map(|c| c.records) {
            records[p].push(r);
        }
        for (p, recs) in points.iter().zip(&records) {
            assert_eq!(recs.len(), 3);
            let alone = eng
                .run_batch(&p.plan.sim, &[p.plan.job(2)], &Progress::hidden())
                .unwrap();
            assert_eq!(recs[2].arm, 2);
            assert_eq!(recs[2].outcomes, alone[0]);
        }
        let v = verify_on_cpu(crate::engine::EngineKind::Gpu, &points, &records, 4).unwrap();
        assert_eq!(v["arms"], 4);
        assert_eq!(v["max_abs"]["t_track"], 0.0);
        assert_eq!(v["divergence_flags_disagree"], 0);
        assert_eq!(v["within_tolerance"], true);
    }

    #[test]
    fn shards_are_contiguous_disjoint_complete_and_balanced() {
        let mut c = Config::default();
        c.sim.arms = 1000;
        let plan = Plan::new(c).unwrap();
        let w = WorkList::run(&plan, 7);
        for n in [1u64, 2, 3, 4, 7, 143, 200] {
            let mut next = 0;
            let mut sizes = Vec::new();
            for i in 1..=n {
                let r = w.shard_chunks(i, n);
                assert_eq!(r.start, next, "shard {i}/{n} starts where {} ended", i - 1);
                next = r.end;
                sizes.push(r.end - r.start);
            }
            assert_eq!(next, w.chunks(), "{n} shards cover every chunk");
            let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
            if n <= w.chunks() {
                assert!(hi - lo <= 1, "{n} shards: sizes {sizes:?}");
            }
        }
    }
}

//! A tune's rounds on disk: each round is a streamed sweep of its candidates over the arms it
//! adds, committed in `rounds/NN/` of the tune's directory. A whole tune runs every round; a
//! shard (`--shard I/N`) runs its slice of the chunks of the first round not yet complete, in
//! the directory every shard shares, and stops; `--dry-run` only reads (docs/tune.md).

use std::ops::Range;
use std::path::{Path, PathBuf};

use crate::engine::{Engine, EngineKind};
use crate::output::files;
use crate::output::rows::RowsLayout;
use crate::output::store::StudyDir;
use crate::runtime::shard::Shard;
use crate::runtime::signals::StopFlag;
use crate::runtime::stream::{self, Spec};
use crate::runtime::Invocation;
use crate::runtime::{checks, engines};
use crate::setup::config::{Config, Rows};
use crate::stats::state::{PointState, StatsMode};
use crate::study::chunks::WorkList;
use crate::study::manifest::{ArmsField, Manifest, Timings};
use crate::study::points::Point;
use crate::study::spec::EngineChoice;

/// How this invocation treats the rounds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Runs (or finishes) every round.
    Whole,
    /// Runs its slice of the first round not yet complete, then stops.
    Shard(Shard),
    /// Reads the complete rounds and stops at the first one that is not; writes nothing.
    DryRun,
}

/// The race stops at a round this invocation does not finish (a shard's, or a dry run's).
#[derive(Debug)]
pub struct Pending {
    /// From 0.
    pub round: usize,
    pub candidates: usize,
    pub arms: Range<u64>,
    pub committed: u64,
    pub chunks: u64,
    /// The round this invocation ran its slice of, if any (a shard).
    pub ran: Option<usize>,
}

impl std::fmt::Display for Pending {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(
            f,
            "round {} ({} candidates on arms {}..{}): {} of {} chunks committed",
            self.round + 1,
            self.candidates,
            self.arms.start,
            self.arms.end,
            self.committed,
            self.chunks
        )
    }
}

impl std::error::Error for Pending {}

/// The engine, made when a round first needs arms run: a tune whose rounds are all committed
/// (a dry run, or the finish of a sharded tune on a node without the shards' GPU) makes none.
pub struct LazyEngine<'a> {
    choice: &'a EngineChoice,
    base: &'a Config,
    inv: &'a Invocation,
    engine: Option<Box<dyn Engine>>,
    /// The backend the tune's identity names and its engine's description: the recorded ones
    /// of the tune being continued, else this invocation's engine's.
    named: (EngineKind, String),
}

impl<'a> LazyEngine<'a> {
    /// Makes the engine now for a new tune (its identity names the backend); defers it when
    /// `recorded` (backend, description) comes from the tune being continued.
    pub fn new(
        choice: &'a EngineChoice,
        base: &'a Config,
        inv: &'a Invocation,
        recorded: Option<(EngineKind, String)>,
    ) -> anyhow::Result<LazyEngine<'a>> {
        let mut engine = None;
        let named = match recorded {
            Some(r) => r,
            None => {
                let e = make(choice, base, inv)?;
                let named = (e.backend(), e.describe());
                engine = Some(e);
                named
            }
        };
        Ok(LazyEngine {
            choice,
            base,
            inv,
            engine,
            named,
        })
    }

    /// The engine, made on first use; refuses one whose backend is not the recorded one.
    pub fn get(&mut self) -> anyhow::Result<&mut dyn Engine> {
        if self.engine.is_none() {
            let e = make(self.choice, self.base, self.inv)?;
            let b = self.named.0;
            if b != e.backend() {
                crate::usage!(
                    "--backend: the tune there runs on `{b}` and this invocation's engine is `{}` (give --backend {b} on a machine that has it)",
                    e.backend()
                );
            }
            self.engine = Some(e);
        }
        Ok(self.engine.as_deref_mut().expect("made above"))
    }

    pub fn backend(&self) -> EngineKind {
        self.named.0
    }

    /// Refuses what the engine, if made, would refuse for trials of `steps` control steps
    /// (`study::check_engine`).
    pub fn check(&self, steps: u32) -> anyhow::Result<()> {
        match &self.engine {
            Some(e) => checks::check_engine(e.as_ref(), steps),
            None => Ok(()),
        }
    }

    pub fn describe(&self) -> String {
        self.engine
            .as_ref()
            .map_or_else(|| self.named.1.clone(), |e| e.describe())
    }
}

/// The choice's engine, printing the note of a fallback.
fn make(choice: &EngineChoice, base: &Config, inv: &Invocation) -> anyhow::Result<Box<dyn Engine>> {
    let (e, note) = engines::engine_for(choice, base, inv)?;
    if let Some(n) = note {
        crate::engine::notes::note(&n);
    }
    Ok(e)
}

/// What every round shares.
pub struct Rounds<'a> {
    pub out: &'a Path,
    pub points: &'a [Point],
    pub chunk: u64,
    pub quiet: bool,
    pub watch: Option<std::sync::Arc<crate::engine::progress::Watch>>,
    pub mode: Mode,
    /// The round a shard ran its slice of (it runs one round per invocation).
    pub ran: Option<usize>,
    pub engine_s: f64,
    pub stop: StopFlag,
    /// The tune's hash ([`Identity::hash`](crate::study::manifest::Identity::hash)); a round's
    /// chunks seal it with the round's number.
    pub study: u64,
    /// The claim on the tune's directory (told of every commit).
    pub claim: Option<&'a crate::output::claim::Claim>,
}

impl Rounds<'_> {
    /// Round `r`'s spec: the candidates `alive` (renumbered from 0 in `round`) over `arms`;
    /// its chunks seal the tune's hash with the round's number.
    fn round_spec<'p>(
        &self,
        r: usize,
        round: &'p [Point],
        alive: &[usize],
        arms: &Range<u64>,
    ) -> Spec<'p> {
        let man = Manifest {
            candidates: Some(alive.to_vec()),
            arms: Some(ArmsField::Range([arms.start, arms.end])),
            ..Manifest::bare("tune-round")
        };
        Spec {
            work: WorkList::sweep(round, arms.end - arms.start, self.chunk).from_arm(arms.start),
            points: round.len(),
            mode: StatsMode::Exact,
            rows: Rows::None,
            layout: RowsLayout {
                with_point: true,
                plant: None,
            },
            sampled: Default::default(),
            manifest: man,
            study: xxhash_rust::xxh3::xxh3_64(format!("{}/{r}", self.study).as_bytes()),
            quiet: self.quiet,
            watch: self.watch.clone(),
            label: "tune",
            shard: None,
            batch_arms: 0,
            resume_dir: Some(self.out.to_path_buf()),
            shared: false,
            stop: self.stop.clone(),
            claim: None,
        }
    }

    /// Round `r`'s directory.
    pub fn dir(&self, r: usize) -> PathBuf {
        self.out.join("rounds").join(format!("{:02}", r + 1))
    }

    /// Round `r`: the candidates `alive` over `arms`. Returns their states and the arm-steps,
    /// or [`Pending`] when this invocation stops at this round.
    pub fn run(
        &mut self,
        eng: &mut LazyEngine,
        r: usize,
        alive: &[usize],
        arms: Range<u64>,
    ) -> anyhow::Result<(Vec<PointState>, u64)> {
        let round: Vec<Point> = (alive.iter().enumerate())
            .map(|(i, &c)| Point {
                index: i,
                ..self.points[c].clone()
            })
            .collect();
        let dir = self.dir(r);
        let sd = StudyDir::new(&dir);
        let mut spec = self.round_spec(r, &round, alive, &arms);
        spec.claim = self.claim;
        if let Some(res) = stream::load_complete(&spec, &sd)? {
            if self.mode == Mode::Whole {
                let m = stream::finish_manifest(&spec);
                files::write_json(&dir.join("manifest.json"), &m.to_value())?;
            }
            return Ok((res.states, res.arm_steps));
        }
        let chunks = spec.work.chunks();
        let pending = |ran: Option<usize>| -> anyhow::Result<(Vec<PointState>, u64)> {
            let committed = sd.committed()?.len() as u64;
            Err(anyhow::Error::new(Pending {
                round: r,
                candidates: alive.len(),
                arms: arms.clone(),
                committed,
                chunks,
                ran,
            }))
        };
        match self.mode {
            Mode::DryRun => return pending(None),
            Mode::Shard(_) if self.ran.is_some() => return pending(self.ran),
            _ => {}
        }
        let e = eng.get()?;
        spec.batch_arms = checks::batch_arms(e);
        if let Mode::Shard(sh) = self.mode {
            spec.shard = Some((sh, spec.work.shard_chunks(sh.index, sh.count)));
            spec.shared = true;
        }
        let res = stream::stream(e, &spec, &sd, true)?;
        self.engine_s += res.engine_seconds;
        if spec.shard.is_none() {
            files::write_json(
                &dir.join("manifest.json"),
                &stream::finish_manifest(&spec).to_value(),
            )?;
            return Ok((res.states, res.arm_steps));
        }
        self.ran = Some(r);
        let mut m = stream::finish_manifest(&spec);
        m.backend = Some(e.backend());
        m.engine = Some(e.describe());
        m.timings = Some(Timings {
            engine_s: Some(res.engine_seconds),
            arm_steps: Some(res.arm_steps),
            ..Timings::default()
        });
        files::write_json(&spec.manifest_path(&sd), &m.to_value())?;
        match stream::load_complete(&spec, &sd)? {
            Some(all) => Ok((all.states, all.arm_steps)),
            None => pending(Some(r)),
        }
    }
}

/// Reads the manifest of the tune in `out` that a shard or a dry run continues; waits a moment
/// for one being written by a sibling shard that created the directory.
pub fn joined_manifest(out: &Path) -> anyhow::Result<Option<Manifest>> {
    let path = out.join("manifest.json");
    let non_empty = |p: &Path| {
        std::fs::read_dir(p).is_ok_and(|d| {
            d.flatten()
                .any(|e| e.file_name() != crate::output::claim::LOCK_FILE)
        })
    };
    for _ in 0..100 {
        if path.exists() || !non_empty(out) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    if !path.exists() {
        return Ok(None);
    }
    Ok(Some(crate::runtime::identity::resumable(out, "tune")?))
}

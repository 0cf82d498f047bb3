//! `ilcsweep merge DIR... --out DIR`: joins the shards of one study (or partial merges of them)
//! into the outputs of the unsharded run, byte for byte ([`merge_study`]).

use std::path::PathBuf;

use clap::Args;

use crate::runtime::merge_study::{self, Finished, MergeOutcome};
use crate::runtime::Invocation;

/// Options of `merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The shards' directories (or partial merges of them), in any order.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Writes a partial merge (some shards missing) that a later merge completes.
    #[arg(long)]
    pub partial: bool,
    /// Replaces what an earlier run wrote in --out.
    #[arg(long)]
    pub force: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `ilcsweep merge`: checks, gathers the chunks into `--out`, then finishes the study there.
pub fn cmd_merge(a: &MergeArgs) -> anyhow::Result<()> {
    let inv = Invocation {
        force: a.force,
        quiet: a.quiet,
        stop: crate::runtime::signals::on_signals()?,
        argv: std::env::args().collect(),
        env: std::env::vars().collect(),
        ..Invocation::new(&a.out)
    };
    match merge_study::merge(&a.dirs, &inv, a.partial)? {
        MergeOutcome::Partial {
            pieces,
            held,
            total,
        } => println!(
            "partial merge of {pieces} pieces: {held} of {total} chunks in {}; merge it with the rest later",
            a.out.display()
        ),
        MergeOutcome::Whole(Finished::Run(o)) => crate::cli::run::report(o),
        MergeOutcome::Whole(Finished::Sweep(o)) => crate::cli::sweep::report(o),
    }
    Ok(())
}

//! The integration tests, one crate (one link of wgpu, parquet and plotters instead of one per
//! file): each module is what was a file of its own under tests/, run with
//! `cargo test --release --test it` (all) or `cargo test --release --test it gpu::` (a module).
//!
//! All modules share one process. A test that needs an environment variable or a working
//! directory gives it to the child command it starts, never to this process; what the library
//! itself sets process-wide (`NODEVICE_SELECT=1` when a GPU engine is first made, see
//! `engine::gpu::adapter`) is removed from the children that check it (gpu_cli).

mod common;

mod bench_cli;
mod chaos;
mod cli;
mod config_keys;
mod config_props;
mod engine;
mod exit_codes;
mod faults_chunks;
mod faults_safety;
mod gpu;
mod gpu_cli;
mod gpu_faults;
mod guidance;
mod ilc;
mod lanes;
mod layers;
mod noise;
mod physics;
mod plot;
mod point;
mod pulse;
mod replay;
mod reproduce;
mod shards;
mod streaming;
mod sweep;
mod trig;
mod tune;
mod uncertainty;

//! The measurement-noise streams are independent: over 10^6 arm-trials no stream repeats
//! another and none is a shifted copy of another (Philox4x32-10, src/physics/noise.rs). The
//! checker is shown to find both faults in generators built to have them.

use ilcsweep::physics::noise::{noise_key, noise_sample, noise_words};

/// Steps per stream compared: a shift by up to `STEPS − 1` steps is caught.
const STEPS: u32 = 4;

fn block(w: [u32; 4]) -> u128 {
    w.iter().fold(0u128, |a, &x| (a << 32) | x as u128)
}

/// Every 128-bit block of the first `STEPS` steps of `arms × trials` streams of `gen`; returns
/// the number of blocks seen twice (a repeated stream or a shifted copy shares blocks).
fn shared_blocks(arms: u32, trials: u32, gen: impl Fn(u32, u32, u32) -> [u32; 4]) -> usize {
    let mut v: Vec<u128> = Vec::with_capacity((arms * trials * STEPS) as usize);
    for arm in 0..arms {
        for trial in 0..trials {
            for step in 0..STEPS {
                v.push(block(gen(arm, trial, step)));
            }
        }
    }
    v.sort_unstable();
    v.windows(2).filter(|w| w[0] == w[1]).count()
}

#[test]
fn no_repeated_or_shifted_streams_over_a_million_arm_trials() {
    let key = noise_key(1);
    // 100,000 arms × 10 trials = 10^6 arm-trials, 4·10^6 blocks.
    let shared = shared_blocks(100_000, 10, |a, t, s| noise_words(key, a, t, s));
    assert_eq!(shared, 0, "{shared} blocks shared between streams");
    // Neighbouring seeds too (the key's first word).
    let k2 = noise_key(2);
    let both = shared_blocks(1000, 10, |a, t, s| {
        if t < 5 {
            noise_words(key, a, t, s)
        } else {
            noise_words(k2, a, t - 5, s)
        }
    });
    assert_eq!(both, 0);
}

#[test]
fn the_checker_finds_repeats_and_shifts() {
    let key = noise_key(1);
    // A generator that ignores the trial repeats each arm's stream 10 times.
    let repeated = shared_blocks(1000, 10, |a, _t, s| noise_words(key, a, 0, s));
    assert!(repeated >= 1000 * 9 * STEPS as usize, "{repeated}");
    // One whose trial shifts the step (the old hash's fault, made systematic): trial t's stream
    // is trial 0's from step t on.
    let shifted = shared_blocks(1000, 10, |a, t, s| noise_words(key, a, 0, s + t));
    assert!(shifted > 0, "{shifted}");
}

#[test]
fn noise_samples_are_standard_normal() {
    // 4·10^5 samples: mean within 0.01, variance within 0.01 (5 standard errors), all finite.
    let key = noise_key(7);
    let (mut n, mut sum, mut sq) = (0f64, 0f64, 0f64);
    for arm in 0..1000 {
        for step in 0..100 {
            for g in noise_sample::<f64>(key, arm, 3, step) {
                assert!(g.is_finite());
                n += 1.0;
                sum += g;
                sq += g * g;
            }
        }
    }
    let mean = sum / n;
    let var = sq / n - mean * mean;
    assert!(mean.abs() < 0.01, "mean {mean}");
    assert!((var - 1.0).abs() < 0.01, "variance {var}");
}

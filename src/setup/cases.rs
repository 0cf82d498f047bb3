//! The paper's experiments (Figs. 3–8) as configurations: every reading of its law (MODEL.md
//! §3 a, c, d) and the controller variants ([`Case`]: the `--set`s on the paper preset that make
//! it), and the trials the claims read. Running them is `study::cases`, the claims over them
//! `stats::claims`, the files `output::paper`.

use crate::physics::law::{LawKind, Pulse, Reference};

/// The trial indices (0-based) read as "after 5 iterations" and "after 10 iterations": the
/// 5th and the 10th trial.
pub const TRIAL_K5: usize = 4;

pub const TRIAL_K10: usize = 9;

/// Trials per case.
pub const TRIALS: u32 = 10;

/// Substeps for direct torque (the smallest stable count is 2 at Γ = 200; MODEL.md used 4).
pub const DIRECT_SUBSTEPS: u32 = 4;

/// A reading of the law: (a) whose error, (c) which reference states, (d) kept or not.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Reading {
    pub law: LawKind,
    pub reference: Reference,
    pub keep: bool,
}

impl Reading {
    /// The paper's literal reading: eq. 13 with eq. 15 as printed.
    pub const LITERAL: Reading = Reading {
        law: LawKind::Current,
        reference: Reference::Next,
        keep: true,
    };

    pub fn all() -> Vec<Reading> {
        let mut v = Vec::new();
        for law in [LawKind::Current, LawKind::Previous] {
            for reference in [Reference::Next, Reference::Previous, Reference::Desired] {
                for keep in [true, false] {
                    v.push(Reading {
                        law,
                        reference,
                        keep,
                    });
                }
            }
        }
        v
    }

    pub fn id(&self) -> String {
        format!(
            "{}-{}-{}",
            kebab(&self.law),
            kebab(&self.reference),
            if self.keep { "kept" } else { "not-kept" }
        )
    }

    fn sets(&self) -> Vec<String> {
        vec![
            format!("law.kind={}", kebab(&self.law)),
            format!("law.reference={}", kebab(&self.reference)),
            format!("law.keep_rectify={}", self.keep),
        ]
    }
}

pub fn kebab<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// Which variant of the experiment a case is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// The proposed law (shrinking window), U-model.
    Proposed,
    /// The comparison law read as a fixed window (a = 1), U-model.
    Fixed,
    /// The comparison law read as no rectifying term, U-model.
    NoRectify,
    /// The proposed law with direct torque ("without U-model").
    Direct,
}

impl Variant {
    pub fn id(&self) -> &'static str {
        match self {
            Variant::Proposed => "proposed",
            Variant::Fixed => "fixed",
            Variant::NoRectify => "none",
            Variant::Direct => "direct",
        }
    }
}

/// One Monte Carlo case.
#[derive(Clone, Debug)]
pub struct Case {
    pub reading: Reading,
    pub variant: Variant,
    /// A control period other than the paper preset's 1 ms (the sensitivity cases), s.
    pub dt: Option<f64>,
    /// How the rectifying pulse is held over a control period (`law.pulse`). Cases without a
    /// rectifying term (`none`) are the same under both and run once, as `sampled`.
    pub pulse: Pulse,
}

/// The control periods of the sensitivity cases (literal reading), s: the paper gives none.
/// Each with the variants run under the sampled and under the averaged pulse.
pub const SENSITIVITY_DT: [(f64, &[Variant], &[Variant]); 2] = [
    (
        0.000_25,
        &[Variant::Proposed, Variant::Fixed, Variant::NoRectify],
        &[Variant::Proposed, Variant::Fixed],
    ),
    (0.000_1, &[Variant::Proposed], &[Variant::Proposed]),
];

/// The readings also run under the averaged pulse: the current-trial law with the rectifying
/// term kept, where every trial's term, and the sampled pulse's excess area with it, stays in the
/// stored command. Not kept, a trial's term acts in that trial only; the previous-trial law
/// diverges from its second trial under every reading (MODEL.md §3), where the two pulses differ
/// by the 1-2 % of the sampled pulse's excess area (the report says so from the sampled runs).
/// Running all twelve readings under both pulses would double the reproduction's time.
pub fn averaged_readings() -> Vec<Reading> {
    Reading::all()
        .into_iter()
        .filter(|r| r.law == LawKind::Current && r.keep)
        .collect()
}

impl Case {
    pub fn id(&self) -> String {
        let base = if self.variant == Variant::NoRectify {
            // Without a rectifying term the reference and keep choices do not matter.
            format!("none-{}", kebab(&self.reading.law))
        } else {
            format!("{}-{}", self.variant.id(), self.reading.id())
        };
        let base = match self.pulse {
            Pulse::Sampled => base,
            Pulse::Averaged => format!("{base}-averaged"),
        };
        match self.dt {
            Some(dt) => format!("{base}-dt{}ms", dt * 1e3),
            None => base,
        }
    }

    /// The `--set`s of the case on the paper preset.
    pub fn sets(&self) -> Vec<String> {
        let mut s = self.reading.sets();
        match self.variant {
            Variant::Proposed => s.push("law.rectify=shrinking".into()),
            Variant::Fixed => s.push("law.rectify=fixed".into()),
            Variant::NoRectify => s.push("law.rectify=none".into()),
            Variant::Direct => {
                s.push("law.rectify=shrinking".into());
                s.push("controller.kind=direct".into());
                s.push(format!("sim.substeps={DIRECT_SUBSTEPS}"));
            }
        }
        if let Some(dt) = self.dt {
            s.push(format!("sim.dt={dt}"));
        }
        if self.pulse == Pulse::Averaged {
            s.push("law.pulse=averaged".into());
        }
        s
    }
}

/// Every case: each reading × {proposed, fixed, direct}, and no-rectify per law kind, under the
/// sampled pulse; the sensitivity cases; then the same under the averaged pulse for
/// [`averaged_readings`] and the averaged sensitivity cases (the sampled cases first, in the
/// order they had before the averaged ones existed).
pub fn all_cases() -> Vec<Case> {
    let mut v = Vec::new();
    let case = |reading, variant, dt, pulse| Case {
        reading,
        variant,
        dt,
        pulse,
    };
    let variants = [Variant::Proposed, Variant::Fixed, Variant::Direct];
    for reading in Reading::all() {
        for variant in variants {
            v.push(case(reading, variant, None, Pulse::Sampled));
        }
    }
    for law in [LawKind::Current, LawKind::Previous] {
        let reading = Reading {
            law,
            reference: Reference::Next,
            keep: true,
        };
        v.push(case(reading, Variant::NoRectify, None, Pulse::Sampled));
    }
    for (dt, sampled, _) in SENSITIVITY_DT {
        for &variant in sampled {
            v.push(case(Reading::LITERAL, variant, Some(dt), Pulse::Sampled));
        }
    }
    for reading in averaged_readings() {
        for variant in variants {
            v.push(case(reading, variant, None, Pulse::Averaged));
        }
    }
    for (dt, _, averaged) in SENSITIVITY_DT {
        for &variant in averaged {
            v.push(case(Reading::LITERAL, variant, Some(dt), Pulse::Averaged));
        }
    }
    v
}

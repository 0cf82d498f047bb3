//! The checks of `[ilc]` and `init.redraw`/`init.jitter` (`setup::ilc_config`) for the configured
//! law, and each classical law's monotone-convergence condition on the nominal model.

use crate::physics::ilc::{
    design_q, inverse_contraction, lifted_norm_g, pd_contraction, QDesign, QKind,
};
use crate::physics::law::LawKind;
use crate::setup::config::{Config, ConfigError};
use crate::setup::validate::fmt2;

fn bad(key: &str, v: impl std::fmt::Display, why: impl Into<String>) -> ConfigError {
    ConfigError::invalid(key, v, why)
}

/// Checks `[ilc]` and `init.redraw`/`init.jitter` for the configured law; returns the designed
/// Q-filter when the law uses one.
pub fn validate_ilc(c: &Config, steps: u32) -> Result<Option<QDesign>, ConfigError> {
    let i = &c.ilc;
    if !c.init.jitter.iter().all(|x| x.is_finite() && *x >= 0.0) {
        return Err(bad(
            "init.jitter",
            format!("{:?}", c.init.jitter),
            "must be finite and ≥ 0",
        ));
    }
    for (k, v) in [("ilc.lp", i.lp), ("ilc.ld", i.ld)] {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(bad(k, fmt2(v), "gains must be finite"));
        }
    }
    if !(i.forget.is_finite() && i.forget >= 0.0 && i.forget <= 1.0) {
        return Err(bad("ilc.forget", i.forget, "must be in [0, 1]"));
    }
    for (k, v) in [
        ("ilc.gradient_step", i.gradient_step),
        ("ilc.inverse_gain", i.inverse_gain),
        ("ilc.w", i.w),
        ("ilc.rho", i.rho),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(k, v, "must be a finite number > 0"));
        }
    }
    let kind = c.law.kind;
    let q = match kind {
        LawKind::Pd | LawKind::Inverse => Some(q_design(c, steps)?),
        _ => None,
    };
    if kind == LawKind::Inverse && i.q_filter == QKind::None {
        return Err(bad(
            "ilc.q_filter",
            "\"none\"",
            "the inverse law needs a Q-filter: the ZOH double integrator has a sampling zero at z = −1, \
             so its inverse amplifies the Nyquist band trial after trial; use \"zero-phase\" or \"first-order\"",
        ));
    }
    Ok(q)
}

/// The designed Q-filter of `[ilc]` at the configured control period.
pub fn q_design(c: &Config, steps: u32) -> Result<QDesign, ConfigError> {
    let i = &c.ilc;
    if i.q_filter == QKind::ZeroPhase && !(1..=8).contains(&i.q_order) {
        return Err(bad("ilc.q_order", i.q_order, "must be 1 to 8"));
    }
    design_q(i.q_filter, i.q_order, i.q_cutoff, c.sim.dt, steps)
        .map_err(|why| bad("ilc.q_cutoff", i.q_cutoff, why))
}

/// A classical law's monotone-convergence condition on the nominal closed loop, as `validate`
/// reports it.
#[derive(Clone, Debug, PartialEq)]
pub struct IlcCheck {
    /// What is evaluated, in words with the formula.
    pub what: String,
    /// Its value for each joint.
    pub value: [f64; 2],
    /// The bound the value must stay below (or, for the gradient step, above 0 and below).
    pub bound: f64,
    /// Whether the condition holds for both joints.
    pub holds: bool,
}

/// The monotone-convergence condition of the configured classical law (ILC_LAWS.md §2), on the
/// nominal closed loop with `Kp`, `Kd` the current-trial feedback; `None` for the paper's laws.
pub fn ilc_check(c: &Config, steps: u32, q: Option<&QDesign>) -> Option<IlcCheck> {
    let i = &c.ilc;
    let (kp, kd) = if i.feedback {
        (c.law.gamma_p, c.law.gamma_d)
    } else {
        ([0.0; 2], [0.0; 2])
    };
    let dt = c.sim.dt;
    let check = |what: String, value: [f64; 2], bound: f64| {
        let holds = value.iter().all(|v| *v < bound);
        Some(IlcCheck {
            what,
            value,
            bound,
            holds,
        })
    };
    match c.law.kind {
        LawKind::Current | LawKind::Previous => None,
        LawKind::Pd => {
            let q = q?;
            let v = [0, 1].map(|j| pd_contraction(i.lp[j], i.ld[j], i.forget, kp[j], kd[j], dt, q));
            check(
                "PD-type: sup over frequency of |Q|·|λ − L·G| (the frequency-domain condition, S → ∞)".into(),
                v,
                1.0,
            )
        }
        LawKind::Gradient => {
            let v = [0, 1]
                .map(|j| i.gradient_step * lifted_norm_g(kp[j], kd[j], dt, steps).powi(2) / 2.0);
            check(
                format!(
                    "gradient: β·‖G‖²/2 with β = ilc.gradient_step = {} (monotone iff 0 < β < 2/‖G‖²)",
                    i.gradient_step
                ),
                v,
                1.0,
            )
        }
        LawKind::Inverse => {
            let q = q?;
            let v = inverse_contraction(i.inverse_gain, q);
            check(
                "inverse: |1 − β|·sup |Q| on the passband".into(),
                [v, v],
                1.0,
            )
        }
        LawKind::NormOptimal => Some(IlcCheck {
            what: "norm-optimal: monotone in ‖ε‖ on the nominal plant for every w, ρ > 0".into(),
            value: [0.0; 2],
            bound: 1.0,
            holds: true,
        }),
    }
}

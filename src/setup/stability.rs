//! The checks a plan makes before anything runs: RK4's stability on the stiffest closed-loop
//! mode, the sampled feedback gain, and ρ of eq. 16 (Lemma 1's contraction condition).

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use crate::physics::control::ControllerKind;
use crate::physics::law::LawKind;
use crate::physics::model::{mass_matrix, max_inv_mass_eig, trig, ArmParams};
use crate::setup::config::{Config, ConfigError};

/// RK4's stability bound on the negative real axis: |λ h| < 2.785.
pub const RK4_REAL_BOUND: f64 = 2.785_293_563_405_282;

/// The stability check of the plant integration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stability {
    /// Magnitude of the stiffest closed-loop mode, 1/s.
    pub lambda: f64,
    /// Plant step dt/substeps, s.
    pub plant_step: f64,
    /// `lambda · plant_step`, to compare with RK4's bound 2.785.
    pub lambda_h: f64,
    /// The smallest `sim.substeps` that keeps `lambda_h` under the bound.
    pub min_substeps: u32,
    /// The velocity feedback gain times the control period (`κ Γd dt`): ≥ 2 means the feedback,
    /// held over each control period, is unstable whatever the substeps.
    pub sampled_gain: f64,
}

/// ρ of Lemma 1 (eq. 16) for this configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rho {
    /// `sup_q ‖I − M(q)⁻¹ Γd‖₂` with the plant's M, eq. 16 as printed.
    pub eq16: f64,
    /// `‖I − Γd‖₂`: the same with `B = [0; I]`, as the U-model makes it.
    pub u_model: f64,
}

fn spectral_norm(a: &Matrix2<f64>) -> f64 {
    let ata = a.transpose() * a;
    let tr = ata.trace();
    let det = ata.determinant();
    (0.5 * (tr + (tr * tr - 4.0 * det).max(0.0).sqrt())).sqrt()
}

/// ρ of eq. 16 over a grid of q2 (M depends on q2 only).
pub fn rho(plant: &ArmParams<f64>, gamma_d: [f64; 2]) -> Rho {
    let g = Matrix2::new(gamma_d[0], 0.0, 0.0, gamma_d[1]);
    let eq16 = (0..=720)
        .map(|i| {
            let q2 = i as f64 * std::f64::consts::PI / 360.0;
            let m = mass_matrix(plant, &trig(Vector2::new(0.0, q2)));
            let minv = m.try_inverse().unwrap_or_else(Matrix2::zeros);
            spectral_norm(&(Matrix2::identity() - minv * g))
        })
        .fold(0.0, f64::max);
    Rho {
        eq16,
        u_model: spectral_norm(&(Matrix2::identity() - g)),
    }
}

/// Largest eigenvalue of `M⁻¹ M̂` over q2 (how much the plant amplifies the U-model's command).
fn max_gain_ratio(plant: &ArmParams<f64>, nominal: &ArmParams<f64>) -> f64 {
    (0..=720)
        .map(|i| {
            let q2 = i as f64 * std::f64::consts::PI / 360.0;
            let tr = trig(Vector2::new(0.0, q2));
            let m = mass_matrix(plant, &tr);
            let mh = mass_matrix(nominal, &tr);
            let a = m.try_inverse().unwrap_or_else(Matrix2::zeros) * mh;
            let t = a.trace();
            let d = a.determinant();
            0.5 * (t + (t * t - 4.0 * d).max(0.0).sqrt())
        })
        .fold(0.0, f64::max)
}

/// The stiffest mode of the closed loop and what it asks of RK4.
pub fn stability(cfg: &Config, plant: &ArmParams<f64>, nominal: &ArmParams<f64>) -> Stability {
    let p = cfg.plant.mismatch.max_body();
    // Worst case over the per-arm perturbation: masses and inertias scale by (1 ± p).
    let margin = (1.0 + p) / (1.0 - p);
    let kappa = match cfg.controller.kind {
        ControllerKind::UModel => max_gain_ratio(plant, nominal) * margin,
        ControllerKind::Direct => max_inv_mass_eig(plant) / (1.0 - p),
    };
    // The current-trial law and the classical laws feed the error back within the trial.
    let feedback =
        cfg.law.kind == LawKind::Current || (cfg.law.kind.is_classical() && cfg.ilc.feedback);
    let mut lambda: f64 = 0.0;
    let mut sampled: f64 = 0.0;
    if feedback {
        for j in 0..2 {
            let (kd, kp) = (kappa * cfg.law.gamma_d[j], kappa * cfg.law.gamma_p[j]);
            let disc = kd * kd - 4.0 * kp;
            let mag = if disc >= 0.0 {
                0.5 * (kd + disc.sqrt())
            } else {
                kp.sqrt()
            };
            lambda = lambda.max(mag);
            sampled = sampled.max(kd * cfg.sim.dt);
        }
    }
    let plant_step = cfg.sim.dt / cfg.sim.substeps.max(1) as f64;
    let min_substeps = ((lambda * cfg.sim.dt / RK4_REAL_BOUND).floor() as u32 + 1).max(1);
    Stability {
        lambda,
        plant_step,
        lambda_h: lambda * plant_step,
        min_substeps,
        sampled_gain: sampled,
    }
}

/// Refuses a configuration RK4 cannot integrate; warns when the sampled feedback diverges.
pub fn check_stability(
    c: &Config,
    plant: &ArmParams<f64>,
    nominal: &ArmParams<f64>,
) -> Result<(Stability, Vec<String>), ConfigError> {
    let s = &c.sim;
    let stab = stability(c, plant, nominal);
    if stab.lambda_h >= RK4_REAL_BOUND {
        return Err(ConfigError::invalid(
            "sim.substeps",
            s.substeps,
            format!(
                "RK4 is unstable: the stiffest closed-loop mode |λ| = {:.1} 1/s times the plant step {:.3e} s \
                 is {:.3} ≥ {:.3}; use sim.substeps ≥ {}",
                stab.lambda, stab.plant_step, stab.lambda_h, RK4_REAL_BOUND, stab.min_substeps
            ),
        ));
    }
    let mut warnings = Vec::new();
    if stab.sampled_gain >= 2.0 {
        warnings.push(format!(
            "the velocity feedback times the control period is {:.2} ≥ 2: held over each period of sim.dt = {} s \
             it is unstable whatever sim.substeps; expect divergence (a smaller sim.dt or Γd would avoid it)",
            stab.sampled_gain, s.dt
        ));
    }
    Ok((stab, warnings))
}

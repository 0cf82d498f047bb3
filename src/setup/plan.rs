//! A validated configuration ([`Plan`]): physics and sizes checked, the stability of the
//! integration checked, ρ of eq. 16 computed, and the per-arm jobs (initial states,
//! perturbed plants, rectifying vectors) drawn reproducibly from (seed, arm, trial).

use nalgebra::{Matrix2, Vector2, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Serialize;

use crate::physics::control::ControllerKind;
use crate::physics::law::rectify_window;
use crate::physics::law::rectifying_vector;
use crate::physics::law::LawKind;
use crate::physics::law::Reference;
use crate::physics::model::mass_matrix;
use crate::physics::model::max_inv_mass_eig;
use crate::physics::model::min_det_mass;
use crate::physics::model::trig;
use crate::physics::model::ArmParams;
use crate::physics::noise::noise_key;
use crate::physics::rollout::ArmSetup;
use crate::physics::rollout::SimParams;
use crate::physics::rollout::TrialInput;
use crate::physics::trajectory::desired_state0;
use crate::physics::trajectory::Disturbance;
use crate::physics::trajectory::Trajectory;
use crate::setup::config::as_printed_error;
use crate::setup::config::ArmModel;
use crate::setup::config::Config;
use crate::setup::config::ConfigError;
use crate::setup::config::InitKind;

/// RK4's stability bound on the negative real axis: |λ h| < 2.785.
pub const RK4_REAL_BOUND: f64 = 2.785_293_563_405_282;

/// The stability check of the plant integration.
#[derive(Clone, Debug, Serialize)]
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
#[derive(Clone, Debug, Serialize)]
pub struct Rho {
    /// `sup_q ‖I − M(q)⁻¹ Γd‖₂` with the plant's M, eq. 16 as printed.
    pub eq16: f64,
    /// `‖I − Γd‖₂`: the same with `B = [0; I]`, as the U-model makes it.
    pub u_model: f64,
}

/// A validated configuration, ready to run.
#[derive(Clone, Debug)]
pub struct Plan {
    pub config: Config,
    pub sim: SimParams,
    /// The unperturbed setup every arm starts from.
    pub base: ArmSetup<f64>,
    pub trials: u32,
    pub arms: u64,
    pub seed: u64,
    pub stability: Stability,
    pub rho: Rho,
    /// Things worth knowing that do not stop the run.
    pub warnings: Vec<String>,
}

/// One arm's work: its setup and the inputs of each of its trials.
#[derive(Clone, Debug)]
pub struct ArmJob {
    /// The arm's sample index: the stream of its random draws and of its noise.
    pub sample: u64,
    pub setup: ArmSetup<f64>,
    pub inputs: Vec<TrialInput<f64>>,
}

fn pos(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(key, v, "must be a finite number > 0"))
    }
}

fn nonneg(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(key, v, "must be a finite number ≥ 0"))
    }
}

fn finite(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::invalid(key, v, "must be finite"))
    }
}

fn fmt2(v: [f64; 2]) -> String {
    format!("[{}, {}]", v[0], v[1])
}

/// Checks that an arm is physical: positive masses, lengths, inertias; 0 < lc ≤ l; M(q) SPD.
pub fn validate_arm(prefix: &str, p: &ArmParams<f64>) -> Result<(), ConfigError> {
    for (k, v) in [
        ("m1", p.m1),
        ("m2", p.m2),
        ("l1", p.l1),
        ("l2", p.l2),
        ("lc1", p.lc1),
        ("lc2", p.lc2),
        ("i1", p.i1),
        ("i2", p.i2),
    ] {
        pos(&format!("{prefix}.{k}"), v)?;
    }
    nonneg(&format!("{prefix}.g"), p.g)?;
    if p.lc1 > p.l1 {
        return Err(ConfigError::invalid(
            &format!("{prefix}.lc1"),
            p.lc1,
            format!(
                "the centre of mass lies beyond the link (lc1 > l1 = {})",
                p.l1
            ),
        ));
    }
    if p.lc2 > p.l2 {
        return Err(ConfigError::invalid(
            &format!("{prefix}.lc2"),
            p.lc2,
            format!(
                "the centre of mass lies beyond the link (lc2 > l2 = {})",
                p.l2
            ),
        ));
    }
    let (m11, det) = min_det_mass(p);
    if m11 <= 0.0 || det <= 0.0 {
        return Err(ConfigError::invalid(
            prefix,
            format!("min det M = {det:.4}"),
            "M(q) is not positive definite for every q2",
        ));
    }
    Ok(())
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
    let p = cfg.plant.mismatch;
    // Worst case over the per-arm perturbation: masses and inertias scale by (1 ± p).
    let margin = (1.0 + p) / (1.0 - p);
    let kappa = match cfg.controller.kind {
        ControllerKind::UModel => max_gain_ratio(plant, nominal) * margin,
        ControllerKind::Direct => max_inv_mass_eig(plant) / (1.0 - p),
    };
    let feedback = cfg.law.kind == LawKind::Current;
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

/// The number of control steps `S = T/dt`, which must be a whole number.
fn step_count(t_end: f64, dt: f64) -> Result<u32, ConfigError> {
    let s = (t_end / dt).round();
    if (s * dt - t_end).abs() > 1e-9 * t_end {
        return Err(ConfigError::invalid(
            "sim.dt",
            dt,
            format!("sim.t_end = {t_end} must be a whole number of control periods"),
        ));
    }
    if !(1.0..=1e8).contains(&s) {
        return Err(ConfigError::invalid(
            "sim.dt",
            dt,
            format!("gives {s} control steps (1 to 1e8 allowed)"),
        ));
    }
    Ok(s as u32)
}

impl Plan {
    /// Validates `config` and prepares the run.
    pub fn new(config: Config) -> Result<Plan, ConfigError> {
        let c = &config;
        if c.arm.model == ArmModel::AsPrinted {
            return Err(as_printed_error(&c.arm.params()));
        }
        let plant = c.arm.params();
        validate_arm("arm", &plant)?;
        let nominal = c.nominal.params(&plant);
        validate_arm("nominal", &nominal)?;

        let t = &c.trajectory;
        for (k, v) in [
            ("amplitude", t.amplitude),
            ("omega", t.omega),
            ("phase", t.phase),
            ("offset", t.offset),
        ] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(ConfigError::invalid(
                    &format!("trajectory.{k}"),
                    fmt2(v),
                    "must be finite",
                ));
            }
        }
        let pl = &c.plant;
        if !(pl.mismatch.is_finite() && (0.0..1.0).contains(&pl.mismatch)) {
            return Err(ConfigError::invalid(
                "plant.mismatch",
                pl.mismatch,
                "must be in [0, 1)",
            ));
        }
        nonneg("plant.noise_q", pl.noise_q)?;
        nonneg("plant.noise_qd", pl.noise_qd)?;
        let d = &pl.disturbance;
        for (k, v) in [("constant", d.constant), ("amplitude", d.amplitude)] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(ConfigError::invalid(
                    &format!("plant.disturbance.{k}"),
                    fmt2(v),
                    "must be finite",
                ));
            }
        }
        finite("plant.disturbance.omega", d.omega)?;
        finite("plant.disturbance.phase", d.phase)?;
        let ua = c.controller.ua_hat;
        if !ua.iter().all(|x| x.is_finite()) {
            return Err(ConfigError::invalid(
                "controller.ua_hat",
                fmt2(ua),
                "must be finite",
            ));
        }

        let l = &c.law;
        for (k, v) in [("law.gamma_p", l.gamma_p), ("law.gamma_d", l.gamma_d)] {
            if !v.iter().all(|x| x.is_finite() && *x >= 0.0) {
                return Err(ConfigError::invalid(
                    k,
                    fmt2(v),
                    "gains must be finite and ≥ 0",
                ));
            }
        }
        if !(l.a.is_finite() && l.a >= 1.0) {
            return Err(ConfigError::invalid(
                "law.a",
                l.a,
                "must be ≥ 1 (eq. 14 asks a > 1; 1 is the fixed window)",
            ));
        }

        let s = &c.sim;
        pos("sim.t_end", s.t_end)?;
        pos("sim.dt", s.dt)?;
        let steps = step_count(s.t_end, s.dt)?;
        if !(s.substeps >= 1 && s.substeps <= 1000) {
            return Err(ConfigError::invalid(
                "sim.substeps",
                s.substeps,
                "must be 1 to 1000",
            ));
        }
        if !(s.trials >= 1 && s.trials <= 10_000) {
            return Err(ConfigError::invalid(
                "sim.trials",
                s.trials,
                "must be 1 to 10000",
            ));
        }
        if !(s.arms >= 1 && s.arms <= u32::MAX as u64) {
            return Err(ConfigError::invalid(
                "sim.arms",
                s.arms,
                "must be 1 to 4294967295",
            ));
        }
        pos("sim.divergence_bound", s.divergence_bound)?;
        if !(l.h.is_finite() && l.h > 0.0 && l.h < s.t_end) {
            return Err(ConfigError::invalid(
                "law.h",
                l.h,
                format!("must be in (0, T = {})", s.t_end),
            ));
        }

        for (k, v) in [
            ("init.half_width", c.init.half_width),
            ("init.sigma", c.init.sigma),
        ] {
            if !v.iter().all(|x| x.is_finite() && *x >= 0.0) {
                return Err(ConfigError::invalid(
                    k,
                    format!("{v:?}"),
                    "must be finite and ≥ 0",
                ));
            }
        }
        let m = &c.metrics;
        pos("metrics.tol", m.tol)?;
        pos("metrics.epsilon", m.epsilon)?;
        if !(m.tail.is_finite() && m.tail > 0.0 && m.tail <= 1.0) {
            return Err(ConfigError::invalid(
                "metrics.tail",
                m.tail,
                "must be in (0, 1]",
            ));
        }

        let stab = stability(c, &plant, &nominal);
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

        let tail_start = ((1.0 - m.tail) * steps as f64 - 1e-9).ceil().max(0.0) as u32;
        let sim = SimParams {
            dt: s.dt,
            steps,
            substeps: s.substeps,
            controller: c.controller.kind,
            law: l.kind,
            keep_rectify: l.keep_rectify,
            tail_start,
            tol: m.tol,
            bound: s.divergence_bound,
            noise_key: noise_key(s.seed),
        };
        let v2 = |v: [f64; 2]| Vector2::new(v[0], v[1]);
        let base = ArmSetup {
            plant,
            nominal,
            traj: Trajectory {
                amplitude: v2(t.amplitude),
                omega: v2(t.omega),
                phase: v2(t.phase),
                offset: v2(t.offset),
            },
            dist: Disturbance {
                constant: v2(d.constant),
                amplitude: v2(d.amplitude),
                omega: d.omega,
                phase: d.phase,
            },
            ua_hat: v2(ua),
            gamma_p: v2(l.gamma_p),
            gamma_d: v2(l.gamma_d),
            noise_q: pl.noise_q,
            noise_qd: pl.noise_qd,
        };
        let rho = rho(&plant, l.gamma_d);
        Ok(Plan {
            sim,
            base,
            trials: s.trials,
            arms: s.arms,
            seed: s.seed,
            stability: stab,
            rho,
            warnings,
            config,
        })
    }

    /// How many initial states each arm needs: one per trial, plus the state after the last
    /// trial when eq. 15 compares with the next trial's.
    pub fn states_per_arm(&self) -> usize {
        self.trials as usize + usize::from(self.config.law.reference == Reference::Next)
    }

    /// The window of trial `j`'s rectifying pulse, s.
    pub fn window(&self, trial: u32) -> f64 {
        rectify_window(
            self.config.law.rectify,
            self.config.law.a,
            self.config.law.h,
            trial,
        )
    }

    /// The random stream of one purpose of one arm (`trial` selects a block of it).
    fn rng(&self, sample: u64, purpose: u64, block: u64) -> ChaCha8Rng {
        let mut r = ChaCha8Rng::seed_from_u64(self.seed);
        r.set_stream(sample.wrapping_mul(16).wrapping_add(purpose));
        r.set_word_pos((block as u128) << 20);
        r
    }

    /// The initial state of trial `trial` of arm `sample`.
    pub fn initial_state(&self, sample: u64, trial: u32) -> Vector4<f64> {
        let mut r = self.rng(sample, 1, trial as u64);
        let i = &self.config.init;
        let xd0 = desired_state0(&self.base.traj);
        match i.kind {
            InitKind::UnitUniform => Vector4::from_fn(|_, _| r.random::<f64>()),
            InitKind::Box => {
                Vector4::from_fn(|k, _| xd0[k] + i.half_width[k] * (2.0 * r.random::<f64>() - 1.0))
            }
            InitKind::Gaussian => Vector4::from_fn(|k, _| {
                let z: f64 = r.sample(StandardNormal);
                xd0[k] + i.sigma[k] * z
            }),
        }
    }

    /// Arm `sample`'s plant: each parameter scaled by `1 + U(−p, p)` (unchanged when p = 0).
    pub fn plant_of(&self, sample: u64) -> ArmParams<f64> {
        let p = self.config.plant.mismatch;
        let b = self.base.plant;
        if p == 0.0 {
            return b;
        }
        let mut r = self.rng(sample, 2, 0);
        let mut f = |x: f64| x * (1.0 + p * (2.0 * r.random::<f64>() - 1.0));
        ArmParams {
            m1: f(b.m1),
            m2: f(b.m2),
            l1: f(b.l1),
            l2: f(b.l2),
            lc1: f(b.lc1),
            lc2: f(b.lc2),
            i1: f(b.i1),
            i2: f(b.i2),
            g: f(b.g),
        }
    }

    /// The job of arm `sample` with its drawn initial states.
    pub fn job(&self, sample: u64) -> ArmJob {
        let states: Vec<Vector4<f64>> = (0..self.states_per_arm() as u32)
            .map(|j| self.initial_state(sample, j))
            .collect();
        self.job_with_states(sample, &states)
    }

    /// The job of arm `sample` started from the given states (`states_per_arm()` of them).
    pub fn job_with_states(&self, sample: u64, states: &[Vector4<f64>]) -> ArmJob {
        assert!(
            states.len() >= self.states_per_arm(),
            "one initial state per trial (+1 for reference = next)"
        );
        let mut setup = self.base;
        setup.plant = self.plant_of(sample);
        let xd0 = desired_state0(&setup.traj);
        let l = &self.config.law;
        let inputs = (0..self.trials)
            .map(|j| {
                let window = self.window(j);
                let rect = if window > 0.0 {
                    rectifying_vector(
                        l.reference,
                        self.sim.controller,
                        &setup.nominal,
                        setup.gamma_p,
                        &xd0,
                        states,
                        j as usize,
                    )
                } else {
                    Vector2::zeros()
                };
                TrialInput {
                    x0: states[j as usize],
                    rect,
                    window,
                }
            })
            .collect();
        ArmJob {
            sample,
            setup,
            inputs,
        }
    }
}

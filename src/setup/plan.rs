//! The validated plan of a run: the [`Plan`] (shared simulation parameters, the base arm, the
//! checks) and each arm's [`ArmJob`], drawn from (seed, arm, trial) alone.

use nalgebra::{Vector2, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::physics::control::ControllerKind;
use crate::physics::law::{pulse_area, rectify_window, rectifying_vector, Reference};
use crate::physics::model::ArmParams;
use crate::physics::noise::noise_key;
use crate::physics::rollout::{ArmSetup, SimParams, TrialInput};
use crate::physics::trajectory::{desired_state0, Disturbance, Trajectory};
use crate::setup::config::{as_printed_error, ArmModel, Config, ConfigError, InitKind, Redraw};
use crate::setup::ilc_check::{ilc_check, validate_ilc, IlcCheck};
use crate::setup::stability::{check_stability, rho, Rho, Stability};
use crate::setup::validate::{
    validate_arm, validate_init_metrics, validate_inputs, validate_law, validate_sim,
};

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
    /// A classical law's monotone-convergence condition on the nominal model (`validate`).
    pub ilc_check: Option<IlcCheck>,
    /// Things worth knowing that do not stop the run.
    pub warnings: Vec<String>,
}

/// One arm's work: its setup and the inputs of each of its trials.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmJob {
    /// The arm's sample index: the stream of its random draws and of its noise.
    pub sample: u64,
    pub setup: ArmSetup<f64>,
    pub inputs: Vec<TrialInput<f64>>,
    /// Under `init.redraw = "alignment"`, the rectifying vector's reference: trial `j > 0`
    /// starts where trial `j − 1` ended, and `inputs[j].x0` (NaN) and `.rect` are computed by
    /// the engine that ran trial `j − 1` ([`ArmJob::aligned_input`]). `None` otherwise.
    pub align: Option<Reference>,
    /// Each trial's disturbance when it varies between trials (`plant.disturbance.amplitude_sd`,
    /// `.phase_sd`); empty when every trial has `setup.dist`.
    pub dists: Vec<Disturbance<f64>>,
}

impl ArmJob {
    /// The disturbance trial `trial` runs under.
    pub fn dist(&self, trial: usize) -> &Disturbance<f64> {
        self.dists.get(trial).unwrap_or(&self.setup.dist)
    }

    /// Trial `trial`'s input under alignment: from `x0` (the state at which trial `trial − 1`
    /// ended), with the rectifying vector of eq. 15 under the reference (`prev` is trial
    /// `trial − 1`'s start, for `law.reference = "previous"`). Without alignment, or in trial
    /// 0, the planned input.
    pub fn aligned_input(
        &self,
        controller: ControllerKind,
        trial: usize,
        prev: &Vector4<f64>,
        x0: Vector4<f64>,
    ) -> TrialInput<f64> {
        let planned = self.inputs[trial];
        let Some(reference) = self.align.filter(|_| trial > 0) else {
            return planned;
        };
        let s = &self.setup;
        let rect = if planned.window > 0.0 {
            let xd0 = desired_state0(&s.traj);
            rectifying_vector(
                reference,
                controller,
                &s.nominal,
                s.gamma_p,
                &xd0,
                &[*prev, x0],
                1,
            )
        } else {
            Vector2::zeros()
        };
        TrialInput {
            x0,
            rect,
            ..planned
        }
    }

    /// The setup trial `trial` runs under: `setup` with that trial's disturbance.
    pub fn trial_setup(&self, trial: usize) -> ArmSetup<f64> {
        ArmSetup {
            dist: *self.dist(trial),
            ..self.setup
        }
    }
}

/// The parameters every arm of the plan shares.
fn sim_params(c: &Config, steps: u32) -> SimParams {
    let (s, l, m) = (&c.sim, &c.law, &c.metrics);
    let tail_start = ((1.0 - m.tail) * steps as f64 - 1e-9).ceil().max(0.0) as u32;
    SimParams {
        dt: s.dt,
        steps,
        substeps: s.substeps,
        controller: c.controller.kind,
        law: l.kind,
        keep_rectify: l.keep_rectify,
        pulse: l.pulse,
        tail_start,
        tol: m.tol,
        bound: s.divergence_bound,
        noise_key: noise_key(s.seed),
        learning: c.ilc.learning(),
    }
}

/// The base arm: plant, nominal model, trajectory, disturbance and gains, before sampling.
fn arm_setup(c: &Config, plant: ArmParams<f64>, nominal: ArmParams<f64>) -> ArmSetup<f64> {
    let (t, d, l, pl) = (&c.trajectory, &c.plant.disturbance, &c.law, &c.plant);
    let ua = c.controller.ua_hat;
    let v2 = |v: [f64; 2]| Vector2::new(v[0], v[1]);
    // The current-trial feedback is on unless a classical law turns it off (Kp = Kd = 0).
    let fb = !l.kind.is_classical() || c.ilc.feedback;
    let gain = |g: [f64; 2]| if fb { v2(g) } else { Vector2::zeros() };
    ArmSetup {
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
        gamma_p: gain(l.gamma_p),
        gamma_d: gain(l.gamma_d),
        noise_q: pl.noise_q,
        noise_qd: pl.noise_qd,
    }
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
        validate_inputs(c)?;
        validate_law(&c.law)?;
        let steps = validate_sim(c)?;
        validate_init_metrics(c)?;
        let (stab, mut warnings) = check_stability(c, &plant, &nominal)?;
        let q = validate_ilc(c, steps)?;
        let ilc_check = ilc_check(c, steps, q.as_ref());
        if let Some(k) = ilc_check.as_ref().filter(|k| !k.holds) {
            warnings.push(format!(
                "law.kind = \"{}\" is not monotonically convergent on the nominal model: {} = [{:.3}, {:.3}], not below {}",
                crate::setup::cases::kebab(&c.law.kind), k.what, k.value[0], k.value[1], k.bound
            ));
        }
        let sim = sim_params(c, steps);
        let base = arm_setup(c, plant, nominal);
        let rho = rho(&plant, c.law.gamma_d);
        let s = &c.sim;
        let plan = Plan {
            sim,
            base,
            trials: s.trials,
            arms: s.arms,
            seed: s.seed,
            stability: stab,
            rho,
            ilc_check,
            warnings,
            config,
        };
        plan.check_alignment()?;
        Ok(plan)
    }

    /// Alignment with eq. 15 as printed (`law.reference = "next"`) is refused: trial j's
    /// rectifying vector would need x_{j+1}(0) = x_j(T) before trial j has run.
    fn check_alignment(&self) -> Result<(), ConfigError> {
        let c = &self.config;
        let rectifies = (0..self.trials).any(|j| self.window(j) > 0.0);
        if c.init.redraw == Redraw::Alignment && c.law.reference == Reference::Next && rectifies {
            return Err(ConfigError::invalid(
                "init.redraw",
                "\"alignment\"",
                "with law.reference = \"next\" trial j's rectifying vector needs x_{j+1}(0) = x_j(T) before trial j has run; set law.reference = \"previous\" or \"desired\" (or law.rectify = \"none\")",
            ));
        }
        Ok(())
    }

    /// How many initial states each arm needs: one per trial, plus the state after the last
    /// trial when eq. 15 compares with the next trial's.
    pub fn states_per_arm(&self) -> usize {
        self.trials as usize + usize::from(self.config.law.reference == Reference::Next)
    }

    /// The window of trial `j`'s rectifying pulse, s.
    pub fn window(&self, trial: u32) -> f64 {
        if self.sim.law.is_classical() {
            return 0.0;
        }
        rectify_window(
            self.config.law.rectify,
            self.config.law.a,
            self.config.law.h,
            trial,
        )
    }

    /// The area trial `trial`'s rectifying pulse applies over the control grid, as the law holds
    /// it (`law.pulse`): `Σ_n pulse(n·dt)·dt` (eq. 14: 1; 0 without a rectifying term).
    pub fn pulse_area(&self, trial: u32) -> f64 {
        pulse_area(
            self.sim.pulse,
            self.window(trial),
            self.sim.dt,
            self.sim.steps,
        )
    }

    /// The rectifying pulse of every trial: (trial numbered from 1, window in s, applied area).
    pub fn pulse_areas(&self) -> Vec<(u32, f64, f64)> {
        (0..self.trials)
            .map(|j| (j + 1, self.window(j), self.pulse_area(j)))
            .collect()
    }

    /// The `rectifying_pulse` entry of manifest.json: the reading and each trial's area.
    pub fn pulse_json(&self) -> serde_json::Value {
        let l = &self.config.law;
        let trials: Vec<serde_json::Value> = self
            .pulse_areas()
            .into_iter()
            .map(|(j, w, a)| serde_json::json!({"trial": j, "window_s": w, "area": a}))
            .collect();
        serde_json::json!({
            "pulse": l.pulse,
            "rectify": l.rectify,
            "note": "area = sum over control steps n of pulse(n dt) dt, as the law applies it (eq. 14: 1); trials numbered from 1",
            "trials": trials,
        })
    }

    /// The random stream of one purpose of one arm (`trial` selects a block of it).
    fn rng(&self, sample: u64, purpose: u64, block: u64) -> ChaCha8Rng {
        let mut r = ChaCha8Rng::seed_from_u64(self.seed);
        r.set_stream(sample.wrapping_mul(16).wrapping_add(purpose));
        r.set_word_pos((block as u128) << 20);
        r
    }

    /// The initial state of trial `trial` of arm `sample`, as `init.redraw` says: a fresh draw
    /// (`every-trial`), trial 0's draw (`once`), or trial 0's draw plus U(±`init.jitter`) per
    /// component from the arm's own stream (`jitter`; trial 0 is perturbed too); under
    /// `alignment` trial 0's draw, and NaN for the later trials, which start where the trial
    /// before ended.
    pub fn initial_state(&self, sample: u64, trial: u32) -> Vector4<f64> {
        let i = &self.config.init;
        match i.redraw {
            Redraw::EveryTrial => self.draw_state(sample, trial),
            Redraw::Once => self.draw_state(sample, 0),
            // Known only when trial − 1 has run: the engines start from its end state
            // (`ArmJob::aligned_input`).
            Redraw::Alignment if trial > 0 => Vector4::repeat(f64::NAN),
            Redraw::Alignment => self.draw_state(sample, 0),
            Redraw::Jitter => {
                let mut r = self.rng(sample, 3, trial as u64);
                let x = self.draw_state(sample, 0);
                Vector4::from_fn(|k, _| x[k] + i.jitter[k] * (2.0 * r.random::<f64>() - 1.0))
            }
        }
    }

    /// Draw `trial` of arm `sample`'s initial-state stream (`init.kind`).
    fn draw_state(&self, sample: u64, trial: u32) -> Vector4<f64> {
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

    /// Arm `sample`'s plant: each parameter scaled by `1 + U(−p, p)` with its own p of
    /// `plant.mismatch` (unchanged when every p is 0), then each centre of mass capped at its
    /// drawn link length (`MismatchTable` has the rule).
    pub fn plant_of(&self, sample: u64) -> ArmParams<f64> {
        let m = self.config.plant.mismatch;
        let b = self.base.plant;
        if m.is_zero() {
            return b;
        }
        let mut r = self.rng(sample, 2, 0);
        // One draw per parameter in `Mismatch::KEYS` order, perturbed or not.
        let mut f = |x: f64, p: f64| x * (1.0 + p * (2.0 * r.random::<f64>() - 1.0));
        let t = m.0;
        let (m1, m2, l1, l2) = (f(b.m1, t.m1), f(b.m2, t.m2), f(b.l1, t.l1), f(b.l2, t.l2));
        let (lc1, lc2) = (f(b.lc1, t.lc1), f(b.lc2, t.lc2));
        ArmParams {
            m1,
            m2,
            l1,
            l2,
            lc1: lc1.min(l1),
            lc2: lc2.min(l2),
            i1: f(b.i1, t.i1),
            i2: f(b.i2, t.i2),
            g: f(b.g, t.g),
        }
    }

    /// Arm `sample`'s disturbance in each trial when it varies between trials (empty if not):
    /// amplitude `a + σ_a ∘ z_j` and phase `φ + σ_φ z_j` for three independent unit-variance
    /// AR(1) sequences `z_0 = w_0`, `z_j = ρ z_{j−1} + √(1 − ρ²) w_j` over the trials (joint 1's
    /// amplitude, joint 2's, the phase), `w_j` standard normal from block `j` of the arm's
    /// stream 4. Trial `j`'s values depend on (seed, arm, trials 0..=j) only.
    pub fn trial_disturbances(&self, sample: u64) -> Vec<Disturbance<f64>> {
        let d = &self.config.plant.disturbance;
        if !d.varies() {
            return Vec::new();
        }
        let base = self.base.dist;
        let innov = (1.0 - d.rho * d.rho).sqrt();
        let mut z = [0.0f64; 3];
        (0..self.trials)
            .map(|j| {
                let mut r = self.rng(sample, 4, j as u64);
                for zk in z.iter_mut() {
                    let w: f64 = r.sample(StandardNormal);
                    *zk = if j == 0 { w } else { d.rho * *zk + innov * w };
                }
                Disturbance {
                    amplitude: Vector2::new(
                        base.amplitude[0] + d.amplitude_sd[0] * z[0],
                        base.amplitude[1] + d.amplitude_sd[1] * z[1],
                    ),
                    phase: base.phase + d.phase_sd * z[2],
                    ..base
                }
            })
            .collect()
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
            align: (self.config.init.redraw == Redraw::Alignment).then_some(l.reference),
            dists: self.trial_disturbances(sample),
        }
    }
}

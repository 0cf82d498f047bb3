//! One trial of one arm: the control loop, RK4 integration of the plant and the per-trial
//! metrics, generic over the float type. This is the CPU reference; `shaders/rollout.wgsl`
//! mirrors it function for function (`integrate_step`, `rk4_step`, `metric_observe`,
//! `rollout_trial`; `control_step` is in `physics::law`).
//!
//! [`rollout_lanes`] is written over [`Real`], so it runs one arm in `f64`/`f32` and several
//! arms at once in SIMD lanes ([`F64s`](crate::physics::lanes::F64s)); what differs between
//! lanes (divergence, the noise switch, the disturbance's sine) goes through masks, and a
//! diverged lane keeps stepping from its initial state, its results ignored, until every lane
//! has diverged. [`rollout_trial`] is the scalar entry point.

use nalgebra::{Vector2, Vector4};

use crate::physics::control::{control_torque, ControllerKind};
use crate::physics::law::{control_step, rectify_pulse, ErrorSink, LawKind, Learning, Pulse};
use crate::physics::model::{state_derivative, state_trig, trig, ArmParams, Trig};
use crate::physics::noise::noise_sample;
use crate::physics::real::{Mask, Real, RealScalar};
use crate::physics::trajectory::{desired, disturbance, DesiredAt, Disturbance, Trajectory};

/// Everything numeric that may differ from arm to arm (a sweep's grid point, a Monte Carlo
/// sample's perturbed plant).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmSetup<T> {
    /// The simulated plant (possibly perturbed from `nominal`).
    pub plant: ArmParams<T>,
    /// The controller's model `M̂, Ĉ, Ĝ`.
    pub nominal: ArmParams<T>,
    /// The desired trajectory.
    pub traj: Trajectory<T>,
    /// Disturbance torque acting on the plant.
    pub dist: Disturbance<T>,
    /// The controller's estimate `û_a` of the disturbance, N·m (default 0).
    pub ua_hat: Vector2<T>,
    /// Learning gain on the position error (diagonal of Γ), 1/s² under the U-model.
    pub gamma_p: Vector2<T>,
    /// Learning gain on the velocity error (diagonal of Γ), 1/s under the U-model.
    pub gamma_d: Vector2<T>,
    /// Standard deviation of the measurement noise on q, rad.
    pub noise_q: T,
    /// Standard deviation of the measurement noise on q̇, rad/s.
    pub noise_qd: T,
}

impl<T: RealScalar> ArmSetup<T> {
    /// The same setup in another float type.
    pub fn cast<U: RealScalar>(&self) -> ArmSetup<U> {
        let v = |x: Vector2<T>| Vector2::new(U::lit(x[0].to_f64()), U::lit(x[1].to_f64()));
        let s = |x: T| U::lit(x.to_f64());
        ArmSetup {
            plant: self.plant.cast(),
            nominal: self.nominal.cast(),
            traj: Trajectory {
                amplitude: v(self.traj.amplitude),
                omega: v(self.traj.omega),
                phase: v(self.traj.phase),
                offset: v(self.traj.offset),
            },
            dist: Disturbance {
                constant: v(self.dist.constant),
                amplitude: v(self.dist.amplitude),
                omega: s(self.dist.omega),
                phase: s(self.dist.phase),
            },
            ua_hat: v(self.ua_hat),
            gamma_p: v(self.gamma_p),
            gamma_d: v(self.gamma_d),
            noise_q: s(self.noise_q),
            noise_qd: s(self.noise_qd),
        }
    }
}

/// What is the same for every arm of a batch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimParams {
    /// Control period, s.
    pub dt: f64,
    /// Control steps per trial, `S = T/dt`.
    pub steps: u32,
    /// RK4 plant steps per control step.
    pub substeps: u32,
    /// Controller kind.
    pub controller: ControllerKind,
    /// Learning law kind.
    pub law: LawKind,
    /// Whether the rectifying term stays in the stored command.
    pub keep_rectify: bool,
    /// How the rectifying pulse is held over a control period (`law.pulse`).
    pub pulse: Pulse,
    /// First sample index of the tail window.
    pub tail_start: u32,
    /// Tracking tolerance, rad.
    pub tol: f64,
    /// A state component beyond this magnitude (or non-finite) marks divergence.
    pub bound: f64,
    /// 32-bit key of the measurement noise.
    pub noise_key: u32,
    /// The classical laws' settings (`[ilc]`; unused by the paper's laws).
    pub learning: Learning,
}

/// The inputs of one trial the CPU prepares for each arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrialInput<T> {
    /// Initial state `x_j(0)`.
    pub x0: Vector4<T>,
    /// Rectifying vector `R_j = B(0)⁺ X_j`.
    pub rect: Vector2<T>,
    /// Window of the pulse `φ_j`, s (0 for none).
    pub window: T,
}

/// Per-joint metrics of one trial, over the control grid `t_n = n·dt`, `n = 0..=S`.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize)]
pub struct TrialMetrics {
    /// sup |e| over [0, T], rad.
    pub sup: [f64; 2],
    /// RMS of e over the S+1 samples, rad.
    pub rms: [f64; 2],
    /// sup |e| over the tail samples `t_n ≥ (1 − tail)·T`, rad.
    pub tail: [f64; 2],
    /// |e(T)|, rad.
    pub end: [f64; 2],
    /// Tracking time t*, s: `t_{m+1}` for the last sample `m` with |e1| or |e2| > tol.
    pub t_track: f64,
}

/// How one trial of one arm ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TrialOutcome {
    /// The trial ran to the end.
    Done(TrialMetrics),
    /// The state left the bound during this trial, or an earlier trial diverged.
    Diverged,
}

impl TrialOutcome {
    pub fn metrics(&self) -> Option<&TrialMetrics> {
        match self {
            TrialOutcome::Done(m) => Some(m),
            TrialOutcome::Diverged => None,
        }
    }
}

/// Running metrics of a trial (twin of `MetricAcc` / `metric_observe` in WGSL).
#[derive(Clone, Copy, Debug)]
pub struct MetricAcc<T: Real> {
    pub sup: Vector2<T>,
    pub sumsq: Vector2<T>,
    pub tail: Vector2<T>,
    /// Last sample index with an error beyond tol, -1 if none yet (per lane).
    pub last_bad: T::Index,
}

impl<T: Real> MetricAcc<T> {
    pub fn new() -> Self {
        MetricAcc {
            sup: Vector2::zeros(),
            sumsq: Vector2::zeros(),
            tail: Vector2::zeros(),
            last_bad: T::index_none(),
        }
    }

    /// Lane `i`'s accumulator.
    pub fn lane(&self, i: usize) -> MetricAcc<T::Scalar> {
        let v = |x: Vector2<T>| Vector2::new(x[0].lane(i), x[1].lane(i));
        MetricAcc {
            sup: v(self.sup),
            sumsq: v(self.sumsq),
            tail: v(self.tail),
            last_bad: T::index_lane(self.last_bad, i),
        }
    }
}

impl<T: Real> Default for MetricAcc<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// The most lanes a lane type holds (`F64s<16>`: two AVX-512 vectors).
pub const MAX_LANES: usize = 16;

/// The larger of `a` and `b` per lane, NaN if `b` is: the shader's maxima on bit patterns
/// (`metric_observe` in `shaders/common.wgsl`), where `max` would drop a NaN. (`a` is a running
/// maximum, never NaN before a NaN `b`.)
#[inline(always)]
fn max_nan<T: Real>(a: T, b: T) -> T {
    T::select(b.less_eq(a), a, b)
}

/// Adds the true error `e` of sample `n` to the running metrics. A NaN error is kept in the
/// maxima (and makes the trial diverged, [`metrics_finite`]) and counts as beyond tol.
#[inline(always)]
pub fn metric_observe<T: Real>(
    acc: &mut MetricAcc<T>,
    n: u32,
    e: Vector2<T>,
    tail_start: u32,
    tol: T,
) {
    let ae = Vector2::new(e[0].abs(), e[1].abs());
    let sup = |a: Vector2<T>| Vector2::new(max_nan(a[0], ae[0]), max_nan(a[1], ae[1]));
    acc.sup = sup(acc.sup);
    acc.sumsq += e.component_mul(&e);
    if n >= tail_start {
        acc.tail = sup(acc.tail);
    }
    T::index_mark(
        &mut acc.last_bad,
        !(ae[0].less_eq(tol) & ae[1].less_eq(tol)),
        n as i64,
    );
}

/// A finished trial's outcome: its metrics, or diverged if they are not finite.
pub fn trial_outcome<T: RealScalar>(
    acc: &MetricAcc<T>,
    e_end: Vector2<T>,
    sim: &SimParams,
) -> TrialOutcome {
    if metrics_finite(acc, e_end) {
        TrialOutcome::Done(metric_finish(acc, e_end, sim))
    } else {
        TrialOutcome::Diverged
    }
}

/// Whether a finished trial's accumulators and |e(T)| are all finite; if not the trial counts as
/// diverged (twin of the `finite2` test in `lane_finish`, `shaders/rollout.wgsl`).
pub fn metrics_finite<T: RealScalar>(acc: &MetricAcc<T>, e_end: Vector2<T>) -> bool {
    [acc.sup, acc.sumsq, acc.tail, e_end]
        .iter()
        .all(|v| v.iter().all(|c| c.to_f64().is_finite()))
}

/// The metrics of a finished trial from its accumulator and its last error `e(T)`.
pub fn metric_finish<T: RealScalar>(
    acc: &MetricAcc<T>,
    e_end: Vector2<T>,
    sim: &SimParams,
) -> TrialMetrics {
    let samples = (sim.steps + 1) as f64;
    let t_end = sim.steps as f64 * sim.dt;
    let t_track = if acc.last_bad < 0 {
        0.0
    } else if acc.last_bad as u32 >= sim.steps {
        t_end
    } else {
        (acc.last_bad + 1) as f64 * sim.dt
    };
    let f = |v: Vector2<T>| [v[0].to_f64(), v[1].to_f64()];
    TrialMetrics {
        sup: f(acc.sup),
        rms: [
            (acc.sumsq[0].to_f64() / samples).sqrt(),
            (acc.sumsq[1].to_f64() / samples).sqrt(),
        ],
        tail: f(acc.tail),
        end: f(Vector2::new(e_end[0].abs(), e_end[1].abs())),
        t_track,
    }
}

/// One classical RK4 step of length `h` from time `t` with the command torque `u` held and the
/// disturbance `u_a(t)` evaluated at the stage times.
#[inline(always)]
pub fn rk4_step<T: Real>(
    p: &ArmParams<T>,
    dist: &Disturbance<T>,
    x: &Vector4<T>,
    tr: &Trig<T>,
    u: Vector2<T>,
    t: T,
    h: T,
) -> Vector4<T> {
    let half = T::lit(0.5) * h;
    let (ua0, ua1, ua2) = if dist.has_sine() {
        let sine = dist.sine_mask();
        let ua = |t: T| select2(sine, disturbance(dist, t), dist.constant);
        (ua(t), ua(t + half), ua(t + h))
    } else {
        (dist.constant, dist.constant, dist.constant)
    };
    let k1 = state_derivative(p, x, tr, u - ua0);
    let x2 = x + k1 * half;
    let k2 = state_derivative(p, &x2, &state_trig(&x2), u - ua1);
    let x3 = x + k2 * half;
    let k3 = state_derivative(p, &x3, &state_trig(&x3), u - ua1);
    let x4 = x + k3 * h;
    let k4 = state_derivative(p, &x4, &state_trig(&x4), u - ua2);
    x + (k1 + (k2 + k3) * T::lit(2.0) + k4) * (h / T::lit(6.0))
}

/// Advances the plant over one control period `dt` (from `t`) in `substeps` RK4 steps;
/// `tr = trig` of `x`'s angles (shared with the controller when there is no noise).
#[inline(always)]
pub fn integrate_step<T: Real>(
    p: &ArmParams<T>,
    dist: &Disturbance<T>,
    x: &Vector4<T>,
    tr: &Trig<T>,
    u: Vector2<T>,
    t: T,
    dt: T,
    substeps: u32,
) -> Vector4<T> {
    let h = dt / T::lit(substeps as f64);
    let mut y = rk4_step(p, dist, x, tr, u, t, h);
    for s in 1..substeps {
        y = rk4_step(p, dist, &y, &state_trig(&y), u, t + T::lit(s as f64) * h, h);
    }
    y
}

/// `(y_d(t_n), ẏ_d(t_n))` for `n = 0..=steps`: computed once per arm by the CPU engine and
/// shared by its trials (the shader calls `desired` at each step instead; same values).
pub fn desired_table<T: Real>(
    traj: &Trajectory<T>,
    dt: f64,
    steps: u32,
) -> Vec<(Vector2<T>, Vector2<T>)> {
    let dt = T::lit(dt);
    (0..=steps)
        .map(|n| desired(traj, T::lit(n as f64) * dt))
        .collect()
}

/// Whether every component of the state is within `bound`, per lane (false for NaN: Rust's
/// float comparisons are IEEE-exact; the shader's twin compares bit patterns, which a
/// fast-math compiler cannot rewrite).
#[inline(always)]
pub fn state_ok<T: Real>(x: &Vector4<T>, bound: T) -> T::Mask {
    x[0].abs().less_eq(bound)
        & x[1].abs().less_eq(bound)
        & x[2].abs().less_eq(bound)
        & x[3].abs().less_eq(bound)
}

/// `a` in the lanes of `m`, else `b`.
#[inline(always)]
pub fn select2<T: Real>(m: T::Mask, a: Vector2<T>, b: Vector2<T>) -> Vector2<T> {
    Vector2::new(T::select(m, a[0], b[0]), T::select(m, a[1], b[1]))
}

/// `a` in the lanes of `m`, else `b`.
#[inline(always)]
pub fn select4<T: Real>(m: T::Mask, a: Vector4<T>, b: Vector4<T>) -> Vector4<T> {
    Vector4::new(
        T::select(m, a[0], b[0]),
        T::select(m, a[1], b[1]),
        T::select(m, a[2], b[2]),
        T::select(m, a[3], b[3]),
    )
}

/// Where a trace's samples go.
pub type TraceSink<'a, T> = &'a mut dyn FnMut(&TraceRow<T>);

/// One row of a trace: everything at control step `n`.
#[derive(Clone, Copy, Debug)]
pub struct TraceRow<T> {
    pub n: u32,
    pub t: T,
    pub x: Vector4<T>,
    pub yd: Vector2<T>,
    pub e: Vector2<T>,
    /// Learning output applied over `[t_n, t_{n+1})`; `None` at the last sample `n = S`.
    pub v: Option<Vector2<T>>,
    /// Torque applied over `[t_n, t_{n+1})`; `None` at `n = S`.
    pub u: Option<Vector2<T>>,
    /// The measured `q` and `q̇` the controller saw (the true ones plus the measurement noise);
    /// `None` at `n = S`, where nothing is measured.
    pub measured: Option<(Vector2<T>, Vector2<T>)>,
    /// The rectifying term `φ_j(t_n) R_j` inside `v`; `None` at `n = S`.
    pub rect: Option<Vector2<T>>,
    /// The window `w` of this trial's rectifying pulse, s (0 for none).
    pub window: T,
}

/// Runs trial `trial` of arm `arm` (its global index, for the noise) from `input`, updating the
/// stored command `stored` (one `v` per control step) in place, as the learning law says.
/// `yd_table` is [`desired_table`] of the arm's trajectory. `trace`, if given, receives every
/// sample. `errs`, if given (S + 1 entries), receives the measured error `e_j[n]` of every
/// sample `n = 0..=S`, which the classical laws learn from. Returns the trial's outcome and
/// the state at T (where the next trial starts under `init.redraw = "alignment"`; meaningless
/// if the trial diverged).
pub fn rollout_trial<T: RealScalar>(
    sim: &SimParams,
    arm_setup: &ArmSetup<T>,
    input: &TrialInput<T>,
    arm: u32,
    trial: u32,
    stored: &mut [Vector2<T>],
    yd_table: &[(Vector2<T>, Vector2<T>)],
    trace: Option<TraceSink<'_, T>>,
    errs: Option<&mut [Vector2<T>]>,
) -> (TrialOutcome, Vector4<T>) {
    let (arms, on) = (&[arm], true);
    let end = match errs {
        Some(e) => rollout_lanes(
            sim, arm_setup, input, arms, trial, stored, yd_table, on, trace, e,
        ),
        None => rollout_lanes(
            sim,
            arm_setup,
            input,
            arms,
            trial,
            stored,
            yd_table,
            on,
            trace,
            (),
        ),
    };
    let outcome = if end.alive {
        trial_outcome(&end.acc, end.e_end, sim)
    } else {
        TrialOutcome::Diverged
    };
    (outcome, end.x_end)
}

/// How a trial ended in each lane: whether the lane stayed within the bound, its metrics and
/// its last error `e(T)` (meaningless in a lane that diverged).
#[derive(Clone, Copy, Debug)]
pub struct LaneEnd<T: Real> {
    pub alive: T::Mask,
    pub acc: MetricAcc<T>,
    pub e_end: Vector2<T>,
    /// The state at T (meaningless in a lane that diverged).
    pub x_end: Vector4<T>,
}

/// [`rollout_trial`] for `T::LANES` arms at once (`arms[i]` is lane `i`'s global index): lanes
/// not in `alive` (diverged in an earlier trial) are stepped but not reported. A lane leaves
/// `alive` when its state leaves the bound; it then steps on from its initial state, so that
/// nothing in it overflows; the trial stops when no lane is left. `yd_table` gives the desired
/// trajectory at each step ([`DesiredAt`]). Inlined so that the lane engine compiles it inside
/// its AVX-512/AVX2 functions.
#[inline(always)]
pub fn rollout_lanes<T: Real, Y: DesiredAt<T> + ?Sized>(
    sim: &SimParams,
    arm_setup: &ArmSetup<T>,
    input: &TrialInput<T>,
    arms: &[u32],
    trial: u32,
    stored: &mut [Vector2<T>],
    yd_table: &Y,
    mut alive: T::Mask,
    mut trace: Option<TraceSink<'_, T>>,
    mut errs: impl ErrorSink<T>,
) -> LaneEnd<T> {
    let s = arm_setup;
    let (dt, tol, bound) = (T::lit(sim.dt), T::lit(sim.tol), T::lit(sim.bound));
    let noisy = s.noise_q.not_eq(T::zero()) | s.noise_qd.not_eq(T::zero());
    let mut x = input.x0;
    let mut acc = MetricAcc::new();
    for n in 0..sim.steps {
        let t = T::lit(n as f64) * dt;
        let (yd, ydd) = yd_table.at(n as usize);
        let q = Vector2::new(x[0], x[1]);
        let qd = Vector2::new(x[2], x[3]);
        let e_true = yd - q;
        metric_observe(&mut acc, n, e_true, sim.tail_start, tol);
        // The measurement the controller sees.
        let tr = trig(q);
        let (qm, qdm, trm) = measure(sim, s, noisy, arms, trial, n, q, qd, tr);
        let e = yd - qm;
        let ed = ydd - qdm;
        errs.put(n as usize, e);
        let learn = s.gamma_p.component_mul(&e) + s.gamma_d.component_mul(&ed);
        let rect = input.rect * rectify_pulse(sim.pulse, t, dt, input.window);
        let prev = stored[n as usize];
        let (v, next) = control_step(sim.law, sim.keep_rectify, prev, learn, rect);
        stored[n as usize] = next;
        let u = control_torque(sim.controller, &s.nominal, &trm, qdm, v, s.ua_hat);
        if let Some(f) = trace.as_deref_mut() {
            f(&TraceRow {
                n,
                t,
                x,
                yd,
                e: e_true,
                v: Some(v),
                u: Some(u),
                measured: Some((qm, qdm)),
                rect: Some(rect),
                window: input.window,
            });
        }
        let next_x = integrate_step(&s.plant, &s.dist, &x, &tr, u, t, dt, sim.substeps);
        alive = alive & state_ok(&next_x, bound);
        if !alive.any() {
            return LaneEnd {
                alive,
                acc,
                e_end: Vector2::zeros(),
                x_end: x,
            };
        }
        x = select4(alive, next_x, input.x0);
    }
    let t_end = T::lit(sim.steps as f64) * dt;
    let (yd, _) = yd_table.at(sim.steps as usize);
    let e_end = yd - Vector2::new(x[0], x[1]);
    metric_observe(&mut acc, sim.steps, e_end, sim.tail_start, tol);
    record_end(sim, s, noisy, arms, trial, &x, yd, &mut errs);
    if let Some(f) = trace {
        f(&end_row(sim.steps, t_end, x, yd, e_end, input.window));
    }
    LaneEnd {
        alive,
        acc,
        e_end,
        x_end: x,
    }
}

/// Keeps the error measured at T in `errs` (when the sink keeps errors), as at every step:
/// the classical laws' last ε.
#[inline(always)]
fn record_end<T: Real, E: ErrorSink<T>>(
    sim: &SimParams,
    s: &ArmSetup<T>,
    noisy: T::Mask,
    arms: &[u32],
    trial: u32,
    x: &Vector4<T>,
    yd: Vector2<T>,
    errs: &mut E,
) {
    if E::ON {
        let q = Vector2::new(x[0], x[1]);
        let qd = Vector2::new(x[2], x[3]);
        let (qm, _, _) = measure(sim, s, noisy, arms, trial, sim.steps, q, qd, trig(q));
        errs.put(sim.steps as usize, yd - qm);
    }
}

/// The trace's row at the end of a trial (step `n` = S, time `t` = T): no command is applied.
fn end_row<T: Real>(
    n: u32,
    t: T,
    x: Vector4<T>,
    yd: Vector2<T>,
    e: Vector2<T>,
    window: T,
) -> TraceRow<T> {
    TraceRow {
        n,
        t,
        x,
        yd,
        e,
        v: None,
        u: None,
        measured: None,
        rect: None,
        window,
    }
}

/// The measured `q`, `q̇` and `trig(q)` the controller sees at step `n`: the true ones plus the
/// measurement noise in the lanes of `noisy`, where `tr = trig(q)`.
#[inline(always)]
fn measure<T: Real>(
    sim: &SimParams,
    s: &ArmSetup<T>,
    noisy: T::Mask,
    arms: &[u32],
    trial: u32,
    n: u32,
    q: Vector2<T>,
    qd: Vector2<T>,
    tr: Trig<T>,
) -> (Vector2<T>, Vector2<T>, Trig<T>) {
    if !noisy.any() {
        return (q, qd, tr);
    }
    // One Philox block per lane gives its four components (twin of `noise_sample` in WGSL).
    assert!(
        T::LANES <= MAX_LANES,
        "a lane type of more than {MAX_LANES} lanes"
    );
    let mut w = [[<T::Scalar as num_traits::Zero>::zero(); 4]; MAX_LANES];
    for (i, wi) in w.iter_mut().enumerate().take(T::LANES) {
        *wi = noise_sample::<T::Scalar>(sim.noise_key, arms[i], trial, n);
    }
    let g = |c: usize| T::from_lanes(|i| w[i][c]);
    let qm = q + Vector2::new(g(0), g(1)) * s.noise_q;
    let qdm = qd + Vector2::new(g(2), g(3)) * s.noise_qd;
    let trm = Trig::select(noisy, trig(qm), tr);
    (select2(noisy, qm, q), select2(noisy, qdm, qd), trm)
}

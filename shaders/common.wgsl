// Shared WGSL of the ilcsweep GPU engine: the plant, the desired trajectory, the disturbance,
// the measurement-noise hash, the controllers, the learning law and the integrator.
//
// Every function here has a twin of the same name in the Rust reference (src/physics/model.rs,
// src/physics/trajectory.rs, src/physics/noise.rs, src/physics/control.rs, src/physics/law.rs, src/physics/rollout.rs), written to look
// alike on purpose: change both together. Structs and constants must be kept in sync with
// src/engine/gpu/types.rs.
//
// Numerics (docs/gpu.md): f32 throughout; no builtin sin/cos (the project's own `sin_cos`,
// exact reduction with or without FMA); time computed from the integer step (t = f32(n) * dt,
// exact for n <= 2^24, which the host enforces); every finiteness and tolerance test, and every
// running maximum, is done on bit patterns (integer operations), because WGSL lets a compiler
// assume that no NaN or Inf occurs and wgpu compiles Metal with fast math: `!(a <= b)` may
// become `a > b` and `max` may drop a NaN, but no rewrite changes an integer comparison.

// Keep in sync with WORKGROUP_SIZE in src/engine/gpu/types.rs.
const WORKGROUP_SIZE: u32 = 64u;
// Keep in sync with ControllerKind::code() in src/physics/control.rs.
const CONTROLLER_U_MODEL: u32 = 0u;
const CONTROLLER_DIRECT: u32 = 1u;
// Keep in sync with LawKind::code() in src/physics/law.rs.
const LAW_CURRENT: u32 = 0u;
const LAW_PREVIOUS: u32 = 1u;
// The classical laws (LawKind::is_classical: law >= LAW_PD), learned between trials (learn.wgsl).
const LAW_PD: u32 = 2u;
const LAW_GRADIENT: u32 = 3u;
const LAW_INVERSE: u32 = 4u;
const LAW_NORM_OPTIMAL: u32 = 5u;
// Keep in sync with Pulse::code() in src/physics/law.rs.
const PULSE_SAMPLED: u32 = 0u;
const PULSE_AVERAGED: u32 = 1u;
// Keep in sync with STATUS_* in src/engine/gpu/types.rs.
const STATUS_RUNNING: u32 = 0u;
const STATUS_DONE: u32 = 1u;
const STATUS_DIVERGED: u32 = 2u;

const PI: f32 = 3.14159265358979323846;
const TWO_PI: f32 = 6.28318530717958647692;

// ---- structs shared with the host (keep in sync with src/engine/gpu/types.rs) ----

// Twin of ArmParams<f32> (src/physics/model.rs); GpuArmParams on the host.
struct ArmParams {
    m1: f32, m2: f32, l1: f32, l2: f32, lc1: f32, lc2: f32, i1: f32, i2: f32, g: f32,
}

// Twin of Trajectory<f32> (src/physics/trajectory.rs); GpuTrajectory on the host.
struct Trajectory {
    amplitude: vec2<f32>,
    omega: vec2<f32>,
    phase: vec2<f32>,
    offset: vec2<f32>,
}

// Twin of Disturbance<f32> (src/physics/trajectory.rs); GpuDisturbance on the host.
struct Disturbance {
    constant: vec2<f32>,
    amplitude: vec2<f32>,
    omega: f32,
    phase: f32,
}

// Twin of ArmSetup<f32> (src/physics/rollout.rs) plus the arm's global index; GpuArmSetup on the host.
struct ArmSetup {
    traj: Trajectory,
    dist: Disturbance,
    ua_hat: vec2<f32>,
    gamma_p: vec2<f32>,
    gamma_d: vec2<f32>,
    noise_q: f32,
    noise_qd: f32,
    sample: u32,
    // The arm's pair of norm-optimal gain tables (learn.wgsl; 0 for the other laws).
    learn_table: u32,
    plant: ArmParams,
    nominal: ArmParams,
}

// Twin of TrialInput<f32> (src/physics/rollout.rs); GpuTrialInput on the host.
struct TrialInput {
    x0: vec4<f32>,
    rect: vec2<f32>,
    window: f32,
    _pad: u32,
}

// The per-arm state that persists between segments and trials; GpuArmState on the host.
// `stamp`: the stamp of the last segment that ran on this arm (see Segment.stamp).
struct ArmState {
    x: vec4<f32>,
    sup: vec2<f32>,
    sumsq: vec2<f32>,
    tail: vec2<f32>,
    end: vec2<f32>,
    last_bad: i32,
    status: u32,
    stamp: u32,
    _pad1: u32,
}

// SimParams of src/physics/rollout.rs in f32; GpuSim on the host.
// (The controller, the law, keep_rectify, the pulse and the substeps are pipeline constants: see
// rollout.wgsl.)
struct Sim {
    dt: f32,
    tol: f32,
    bound: f32,
    noise_key: u32,
    steps: u32,
    tail_start: u32,
    _pad0: u32,
    _pad1: u32,
}

// The control steps [n0, n1) of one dispatch, of trial `trial`; GpuSegment on the host.
// `stamp`: a number the host increases by one for every segment it submits. An arm runs the
// segment only if its state carries the previous segment's stamp (or is fresh: stamp 0 at the
// first segment of trial 0), and then stamps it with this one, so that a submission that did
// not run (Metal reports a failed command buffer as completed) leaves a stale stamp that the
// host sees in the readback, in this trial and in every later one.
struct Segment {
    n0: u32,
    n1: u32,
    trial: u32,
    stamp: u32,
}

// One chunk of arms: how many, and the layout of its stored command (the element of arm i
// holding steps 2p and 2p + 1 at i * arm_stride + p * pair_stride); GpuChunk on the host.
// `lanes`: invocations; n_arms, or ceil(n_arms / 2) with PAIR (invocation g runs arms g and
// g + lanes).
struct Chunk {
    n_arms: u32,
    arm_stride: u32,
    pair_stride: u32,
    lanes: u32,
}

// ---- src/physics/model.rs ----

struct Trig {
    c1: f32,
    s2: f32,
    c2: f32,
    c12: f32,
}

fn trig(q: vec2<f32>) -> Trig {
    let sc = sin_cos(q);
    let s1 = sc.x;
    let c1 = sc.z;
    let s2 = sc.y;
    let c2 = sc.w;
    return Trig(c1, s2, c2, c1 * c2 - s1 * s2);
}

// WGSL matrices are column-major: mat2x2(col0, col1). M is symmetric.
fn mass_matrix(p: ArmParams, tr: Trig) -> mat2x2<f32> {
    let m22 = p.m2 * p.lc2 * p.lc2 + p.i2;
    let m12 = m22 + p.m2 * p.l1 * p.lc2 * tr.c2;
    let m11 = p.m1 * p.lc1 * p.lc1
        + p.m2 * (p.l1 * p.l1 + p.lc2 * p.lc2 + 2.0 * p.l1 * p.lc2 * tr.c2)
        + p.i1
        + p.i2;
    return mat2x2<f32>(vec2<f32>(m11, m12), vec2<f32>(m12, m22));
}

// C = [[h qd2, h (qd1 + qd2)], [-h qd1, 0]] (rows), stored by columns.
fn coriolis(p: ArmParams, tr: Trig, qd: vec2<f32>) -> mat2x2<f32> {
    let h = -p.m2 * p.l1 * p.lc2 * tr.s2;
    return mat2x2<f32>(vec2<f32>(h * qd.y, -h * qd.x), vec2<f32>(h * (qd.x + qd.y), 0.0));
}

fn gravity(p: ArmParams, tr: Trig) -> vec2<f32> {
    let g2 = p.m2 * p.lc2 * p.g * tr.c12;
    return vec2<f32>((p.m1 * p.lc1 + p.m2 * p.l1) * p.g * tr.c1 + g2, g2);
}

// m * v with fused multiply-adds (the host's nalgebra product, one rounding less per row).
fn mat_vec(m: mat2x2<f32>, v: vec2<f32>) -> vec2<f32> {
    return fma(m[0], vec2<f32>(v.x), m[1] * v.y);
}

// m[col][row]: the host's m[(r, c)] is m[c][r] here. One reciprocal instead of two divisions
// (a rounding-level difference from the host's twin; divisions are slow on lavapipe).
fn solve2(m: mat2x2<f32>, b: vec2<f32>) -> vec2<f32> {
    let inv_det = 1.0 / fma(m[0][0], m[1][1], -m[1][0] * m[0][1]);
    return vec2<f32>(
        fma(m[1][1], b.x, -m[1][0] * b.y) * inv_det,
        fma(m[0][0], b.y, -m[0][1] * b.x) * inv_det,
    );
}

// The Rust twin takes tr = trig(q) too (the rollout shares it with the controller).
fn arm_accel(p: ArmParams, tr: Trig, qd: vec2<f32>, tau: vec2<f32>) -> vec2<f32> {
    let m = mass_matrix(p, tr);
    let rhs = tau - mat_vec(coriolis(p, tr, qd), qd) - gravity(p, tr);
    return solve2(m, rhs);
}

fn state_derivative(p: ArmParams, x: vec4<f32>, tr: Trig, tau: vec2<f32>) -> vec4<f32> {
    let a = arm_accel(p, tr, x.zw, tau);
    return vec4<f32>(x.z, x.w, a.x, a.y);
}

fn state_trig(x: vec4<f32>) -> Trig {
    return trig(x.xy);
}

// ---- src/physics/trajectory.rs ----

// (The host's `reduce_angle` has no twin here: `sin_cos` reduces by itself.)

// (sin x.x, sin x.y, cos x.x, cos x.y) of two angles: the project's own sin_cos, twin of
// `sin_cos` in src/physics/trig.rs (keep in sync; the constants are its PIO2_1..3). The host's
// f64 engine calls fdlibm's kernels (src/physics/real.rs) of the angle reduced to [-pi, pi]
// (`reduce_angle`). Here one Cody-Waite reduction r = x - k pi/2 brings the angle straight to
// |r| <= pi/4, with pi/2 in three f32 parts whose first two have trailing zero bits (8 and 11
// significant bits): k * P1 and k * P2 are exact for |k| <= 2^13 (|x| <= 12,868 rad), so the
// reduction gives the same r whether `fma` fuses or not (HLSL's mad and some SPIR-V drivers do
// not fuse). The minimax polynomials of Cephes' sinf (degree 7) and cosf (degree 8) then give
// both values within 1.2e-7 absolute (one f32 ulp at 1), fused or not (tests/it/trig.rs emulates both): more
// accurate than WGSL's sin/cos (2^-11 absolute, on [-pi, pi] only) and, on lavapipe, several
// times cheaper. The quadrant k mod 4 picks and signs the results by bit operations.
fn sin_cos(x: vec2<f32>) -> vec4<f32> {
    let k = round(x * 0.636619746685028076171875);
    var r = fma(-k, vec2<f32>(1.5703125), x);
    r = fma(-k, vec2<f32>(0.0004837512969970703125), r);
    r = fma(-k, vec2<f32>(7.549790126404332113452255725860595703125e-8), r);
    let r2 = r * r;
    // Horner in fused multiply-adds (lavapipe splits them into a multiply and an add).
    var sp = fma(r2, vec2<f32>(-1.9515295891e-4), vec2<f32>(8.3321608736e-3));
    sp = fma(r2, sp, vec2<f32>(-1.6666654611e-1));
    let sr = fma(r * r2, sp, r);
    var cp = fma(r2, vec2<f32>(2.443315711809948e-5), vec2<f32>(-1.388731625493765e-3));
    cp = fma(r2, cp, vec2<f32>(4.166664568298827e-2));
    let cr = fma(r2 * r2, cp, fma(r2, vec2<f32>(-0.5), vec2<f32>(1.0)));
    // sin(r + k pi/2) = (sin r, cos r, -sin r, -cos r)[k mod 4], cos(r + k pi/2) =
    // (cos r, -sin r, -cos r, sin r)[k mod 4]: swap on odd k, flip the sign bit by bit 1 of k
    // (of k + 1 for cos). Two's complement makes this right for negative k too.
    let q = vec2<u32>(vec2<i32>(k));
    let odd = (q & vec2<u32>(1u)) != vec2<u32>(0u);
    let sa = select(sr, cr, odd);
    let ca = select(cr, sr, odd);
    let s_sign = (q & vec2<u32>(2u)) << vec2<u32>(30u);
    let c_sign = ((q + vec2<u32>(1u)) & vec2<u32>(2u)) << vec2<u32>(30u);
    return vec4<f32>(
        bitcast<vec2<f32>>(bitcast<vec2<u32>>(sa) ^ s_sign),
        bitcast<vec2<f32>>(bitcast<vec2<u32>>(ca) ^ c_sign),
    );
}

struct Desired {
    y: vec2<f32>,
    yd: vec2<f32>,
}

fn desired(tr: Trajectory, t: f32) -> Desired {
    let sc = sin_cos(tr.omega * t + tr.phase);
    return Desired(tr.offset + tr.amplitude * sc.xy, tr.amplitude * tr.omega * sc.zw);
}

// The project's own sin_cos, not the builtin sin (2^-11, and loose on some vendors). The host
// reduces with reduce_angle first (its f64 kernel wants it); sin_cos reduces by itself.
fn disturbance(d: Disturbance, t: f32) -> vec2<f32> {
    let s = sin_cos(vec2<f32>(d.omega * t + d.phase)).x;
    return d.constant + d.amplitude * s;
}

fn has_sine(d: Disturbance) -> bool {
    return d.amplitude.x != 0.0 || d.amplitude.y != 0.0;
}

// ---- src/physics/noise.rs ----

// Philox4x32-10 (Random123): keep in sync with PHILOX_* in src/physics/noise.rs.
const PHILOX_M0: u32 = 0xD2511F53u;
const PHILOX_M1: u32 = 0xCD9E8D57u;
const PHILOX_W0: u32 = 0x9E3779B9u;
const PHILOX_W1: u32 = 0xBB67AE85u;

// (high, low) words of the 64-bit product a * b, from 16-bit halves (WGSL has no 64-bit
// integers); the host takes them from a u64 product.
fn mulhilo(a: u32, b: u32) -> vec2<u32> {
    let a0 = a & 0xffffu;
    let a1 = a >> 16u;
    let b0 = b & 0xffffu;
    let b1 = b >> 16u;
    let p01 = a0 * b1;
    let p10 = a1 * b0;
    let mid = ((a0 * b0) >> 16u) + (p01 & 0xffffu) + (p10 & 0xffffu);
    let hi = a1 * b1 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u);
    return vec2<u32>(hi, a * b);
}

fn philox_round(c: vec4<u32>, k: vec2<u32>) -> vec4<u32> {
    let p0 = mulhilo(PHILOX_M0, c.x);
    let p1 = mulhilo(PHILOX_M1, c.z);
    return vec4<u32>(p1.x ^ c.y ^ k.x, p1.y, p0.x ^ c.w ^ k.y, p0.y);
}

// The ten rounds written out, not a loop: llvmpipe counts the iterations of inner loops against
// its limit of 65,535 per invocation (sizing.rs, LOOP_ITERATIONS), and whether a compiler
// unrolls a loop is up to it.
fn philox4x32_10(ctr: vec4<u32>, key: vec2<u32>) -> vec4<u32> {
    let w = vec2<u32>(PHILOX_W0, PHILOX_W1);
    var c = philox_round(ctr, key);
    c = philox_round(c, key + w);
    c = philox_round(c, key + 2u * w);
    c = philox_round(c, key + 3u * w);
    c = philox_round(c, key + 4u * w);
    c = philox_round(c, key + 5u * w);
    c = philox_round(c, key + 6u * w);
    c = philox_round(c, key + 7u * w);
    c = philox_round(c, key + 8u * w);
    return philox_round(c, key + 9u * w);
}

// Key (noise key, arm), counter (step, trial, 0, 0).
fn noise_words(key: u32, arm: u32, trial: u32, step: u32) -> vec4<u32> {
    return philox4x32_10(vec4<u32>(step, trial, 0u, 0u), vec2<u32>(key, arm));
}

// Box-Muller, both branches. The radicand is clamped at 0: WGSL allows log an absolute error of
// 2^-21 near 1, so log(u1) for u1 just below 1 may come out positive, and sqrt of a negative is
// NaN (which an arm without noise would then multiply by 0).
fn gauss_pair(a: u32, b: u32) -> vec2<f32> {
    let scale = 1.0 / 16777216.0;
    let u1 = f32((a >> 8u) + 1u) * scale;
    let u2 = f32(b >> 8u) * scale;
    let r = sqrt(max(-2.0 * log(u1), 0.0));
    let sc = sin_cos(vec2<f32>(TWO_PI * u2 - PI));
    return vec2<f32>(-r * sc.z, -r * sc.x);
}

// The four standard normals (q1, q2, qd1, qd2) of one control step.
fn noise_sample(key: u32, arm: u32, trial: u32, step: u32) -> vec4<f32> {
    let w = noise_words(key, arm, trial, step);
    return vec4<f32>(gauss_pair(w.x, w.y), gauss_pair(w.z, w.w));
}

// ---- src/physics/control.rs ----

fn u_model_torque(nom: ArmParams, tr: Trig, qd: vec2<f32>, v: vec2<f32>, ua_hat: vec2<f32>) -> vec2<f32> {
    return mat_vec(mass_matrix(nom, tr), v) + mat_vec(coriolis(nom, tr, qd), qd) + gravity(nom, tr) + ua_hat;
}

// tr = trig(q) of the measured q.
fn control_torque(kind: u32, nom: ArmParams, tr: Trig, qd: vec2<f32>, v: vec2<f32>, ua_hat: vec2<f32>) -> vec2<f32> {
    if (kind == CONTROLLER_U_MODEL) {
        return u_model_torque(nom, tr, qd, v, ua_hat);
    }
    return v;
}

// ---- src/physics/law.rs ----

// Eq. 14's pulse sampled at t = t_n. Twin of rectify_phi (keep in sync).
fn rectify_phi(t: f32, window: f32) -> f32 {
    if (window > 0.0 && t < window) {
        return 2.0 / window * (1.0 - t / window);
    }
    return 0.0;
}

// The mean of eq. 14's pulse over [t, t + dt) (0 outside [0, window]): at the period's midpoint
// over a whole period, (r / w)^2 / dt where the window ends within it, written on r = w - t so
// that nothing cancels; continuous at r = dt and r = 0, so f32 rounding of r (or a fused
// multiply-add) moves it by rounding only. Twin of rectify_mean (keep in sync).
fn rectify_mean(t: f32, dt: f32, window: f32) -> f32 {
    if (window > 0.0 && t < window) {
        let r = window - t;
        if (r >= dt) {
            return 2.0 / window * ((r - 0.5 * dt) / window);
        }
        let f = r / window;
        return f * f / dt;
    }
    return 0.0;
}

// The pulse held over the control period from t (law.pulse; `pulse` is the PULSE pipeline
// constant, so only one side is compiled). Twin of rectify_pulse (keep in sync).
fn rectify_pulse(pulse: u32, t: f32, dt: f32, window: f32) -> f32 {
    if (pulse == PULSE_AVERAGED) {
        return rectify_mean(t, dt, window);
    }
    return rectify_phi(t, window);
}

// ---- src/physics/rollout.rs ----

// tr0 = trig(x.xy) (for k1). `sine` stands in for the host's has_sine(dist): the rollout passes
// a pipeline constant; with a zero amplitude the sinusoid adds exactly 0, so the result is the
// same either way.
fn rk4_step(p: ArmParams, dist: Disturbance, x: vec4<f32>, tr0: Trig, u: vec2<f32>, t: f32, h: f32, sine: bool) -> vec4<f32> {
    let half = 0.5 * h;
    var ua0 = dist.constant;
    var ua1 = dist.constant;
    var ua2 = dist.constant;
    if (sine) {
        ua0 = disturbance(dist, t);
        ua1 = disturbance(dist, t + half);
        ua2 = disturbance(dist, t + h);
    }
    // x + k h written as fma(k, h, x): one rounding less than the host, shorter chains.
    let k1 = state_derivative(p, x, tr0, u - ua0);
    let x2 = fma(k1, vec4<f32>(half), x);
    let k2 = state_derivative(p, x2, state_trig(x2), u - ua1);
    let x3 = fma(k2, vec4<f32>(half), x);
    let k3 = state_derivative(p, x3, state_trig(x3), u - ua1);
    let x4 = fma(k3, vec4<f32>(h), x);
    let k4 = state_derivative(p, x4, state_trig(x4), u - ua2);
    return fma(fma(k2 + k3, vec4<f32>(2.0), k1 + k4), vec4<f32>(h / 6.0), x);
}

// tr0 = trig(x.xy) (for the first substep's k1); `sine` as in rk4_step. The rollout passes
// `substeps` as a pipeline constant: a loop whose trip count is unknown at compile time makes
// lavapipe keep the whole loop state in memory, which cost a third of the step.
fn integrate_step(p: ArmParams, dist: Disturbance, x: vec4<f32>, tr0: Trig, u: vec2<f32>, t: f32, dt: f32, substeps: u32, sine: bool) -> vec4<f32> {
    let h = dt / f32(substeps);
    var y = rk4_step(p, dist, x, tr0, u, t, h, sine);
    for (var s = 1u; s < substeps; s++) {
        y = rk4_step(p, dist, y, state_trig(y), u, t + f32(s) * h, h, sine);
    }
    return y;
}

// |v| as bit patterns. Non-negative floats are ordered as their bit patterns, and every NaN
// (0x7f800001 and up, once the sign is cleared) lies above +Inf (0x7f800000): comparisons and
// maxima of these integers order NaN above everything, and no fast-math rewrite touches them.
fn abs_bits2(v: vec2<f32>) -> vec2<u32> {
    return bitcast<vec2<u32>>(v) & vec2<u32>(0x7fffffffu);
}

fn abs_bits4(v: vec4<f32>) -> vec4<u32> {
    return bitcast<vec4<u32>>(v) & vec4<u32>(0x7fffffffu);
}

// Whether every component is within the bound (false for NaN and Inf), on bit patterns. The
// host's twin compares floats, which is exact in Rust.
fn state_ok(x: vec4<f32>, bound: f32) -> bool {
    return all(abs_bits4(x) <= vec4<u32>(bitcast<u32>(bound)));
}

// Whether both components are finite, on bit patterns.
fn finite2(v: vec2<f32>) -> bool {
    return all(abs_bits2(v) < vec2<u32>(0x7f800000u));
}

struct MetricAcc {
    sup: vec2<f32>,
    sumsq: vec2<f32>,
    tail: vec2<f32>,
    last_bad: i32,
}

// The maxima are taken on bit patterns (`sup`, `tail` are non-negative), so a NaN error is kept
// (and turns the arm diverged in lane_finish) instead of being dropped by `max`; an error
// beyond tol, NaN included, is an integer comparison too. Twin of metric_observe (keep in sync).
fn metric_observe(acc: ptr<function, MetricAcc>, n: u32, e: vec2<f32>, tail_start: u32, tol: f32) {
    let ab = abs_bits2(e);
    (*acc).sup = bitcast<vec2<f32>>(max(bitcast<vec2<u32>>((*acc).sup), ab));
    (*acc).sumsq += e * e;
    if (n >= tail_start) {
        (*acc).tail = bitcast<vec2<f32>>(max(bitcast<vec2<u32>>((*acc).tail), ab));
    }
    if (any(ab > vec2<u32>(bitcast<u32>(tol)))) {
        (*acc).last_bad = i32(n);
    }
}

// Twin of control_step in src/physics/law.rs: keep in sync.
struct StepOut {
    v: vec2<f32>,
    next: vec2<f32>,
}

fn control_step(law: u32, keep_rectify: bool, prev: vec2<f32>, learn: vec2<f32>, rect: vec2<f32>) -> StepOut {
    var kept = vec2<f32>(0.0);
    if (keep_rectify) {
        kept = rect;
    }
    if (law == LAW_CURRENT) {
        let v = prev + learn + rect;
        return StepOut(v, prev + learn + kept);
    }
    if (law >= LAW_PD) {
        // A classical law: the stored feedforward plus the current-trial feedback; the
        // feedforward is learned between trials (learn.wgsl).
        return StepOut(prev + learn + rect, prev);
    }
    let v = prev + rect;
    return StepOut(v, prev + kept + learn);
}

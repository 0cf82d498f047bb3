// Shared WGSL of the ilcsweep GPU engine: the plant, the desired trajectory, the disturbance,
// the measurement-noise hash, the controllers, the learning law and the integrator.
//
// Every function here has a twin of the same name in the Rust reference (src/model.rs,
// src/trajectory.rs, src/noise.rs, src/control.rs, src/law.rs, src/rollout.rs), written to look
// alike on purpose: change both together. Structs and constants must be kept in sync with
// src/engine/gpu/types.rs.
//
// Numerics (docs/gpu.md): f32 throughout; sin/cos arguments reduced to [-pi, pi] first; time
// computed from the integer step (t = f32(n) * dt); divergence detected by magnitude only.

// Keep in sync with WORKGROUP_SIZE in src/engine/gpu/types.rs.
const WORKGROUP_SIZE: u32 = 64u;
// Keep in sync with ControllerKind::code() in src/control.rs.
const CONTROLLER_U_MODEL: u32 = 0u;
const CONTROLLER_DIRECT: u32 = 1u;
// Keep in sync with LawKind::code() in src/law.rs.
const LAW_CURRENT: u32 = 0u;
const LAW_PREVIOUS: u32 = 1u;
// Keep in sync with STATUS_* in src/engine/gpu/types.rs.
const STATUS_RUNNING: u32 = 0u;
const STATUS_DONE: u32 = 1u;
const STATUS_DIVERGED: u32 = 2u;

const PI: f32 = 3.14159265358979323846;
const TWO_PI: f32 = 6.28318530717958647692;

// ---- structs shared with the host (keep in sync with src/engine/gpu/types.rs) ----

// Twin of ArmParams<f32> (src/model.rs); GpuArmParams on the host.
struct ArmParams {
    m1: f32, m2: f32, l1: f32, l2: f32, lc1: f32, lc2: f32, i1: f32, i2: f32, g: f32,
}

// Twin of Trajectory<f32> (src/trajectory.rs); GpuTrajectory on the host.
struct Trajectory {
    amplitude: vec2<f32>,
    omega: vec2<f32>,
    phase: vec2<f32>,
    offset: vec2<f32>,
}

// Twin of Disturbance<f32> (src/trajectory.rs); GpuDisturbance on the host.
struct Disturbance {
    constant: vec2<f32>,
    amplitude: vec2<f32>,
    omega: f32,
    phase: f32,
}

// Twin of ArmSetup<f32> (src/rollout.rs) plus the arm's global index; GpuArmSetup on the host.
struct ArmSetup {
    traj: Trajectory,
    dist: Disturbance,
    ua_hat: vec2<f32>,
    gamma_p: vec2<f32>,
    gamma_d: vec2<f32>,
    noise_q: f32,
    noise_qd: f32,
    sample: u32,
    _pad: u32,
    plant: ArmParams,
    nominal: ArmParams,
}

// Twin of TrialInput<f32> (src/rollout.rs); GpuTrialInput on the host.
struct TrialInput {
    x0: vec4<f32>,
    rect: vec2<f32>,
    window: f32,
    _pad: u32,
}

// The per-arm state that persists between segments and trials; GpuArmState on the host.
struct ArmState {
    x: vec4<f32>,
    sup: vec2<f32>,
    sumsq: vec2<f32>,
    tail: vec2<f32>,
    end: vec2<f32>,
    last_bad: i32,
    status: u32,
    _pad0: u32,
    _pad1: u32,
}

// SimParams of src/rollout.rs in f32; GpuSim on the host.
struct Sim {
    dt: f32,
    tol: f32,
    bound: f32,
    noise_key: u32,
    steps: u32,
    substeps: u32,
    controller: u32,
    law: u32,
    keep_rectify: u32,
    tail_start: u32,
    _pad0: u32,
    _pad1: u32,
}

// The control steps [n0, n1) of one dispatch, of trial `trial`; GpuSegment on the host.
struct Segment {
    n0: u32,
    n1: u32,
    trial: u32,
    _pad: u32,
}

// One chunk of arms: how many, and the row stride of its stored command; GpuChunk on the host.
struct Chunk {
    n_arms: u32,
    stride: u32,
    _pad0: u32,
    _pad1: u32,
}

// ---- src/model.rs ----

struct Trig {
    c1: f32,
    s2: f32,
    c2: f32,
    c12: f32,
}

fn trig(q: vec2<f32>) -> Trig {
    let a1 = reduce_angle(q.x);
    let a2 = reduce_angle(q.y);
    let s1 = sin(a1);
    let c1 = cos(a1);
    let s2 = sin(a2);
    let c2 = cos(a2);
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

// m[col][row]: the host's m[(r, c)] is m[c][r] here.
fn solve2(m: mat2x2<f32>, b: vec2<f32>) -> vec2<f32> {
    let det = m[0][0] * m[1][1] - m[1][0] * m[0][1];
    return vec2<f32>(
        (m[1][1] * b.x - m[1][0] * b.y) / det,
        (m[0][0] * b.y - m[0][1] * b.x) / det,
    );
}

fn arm_accel(p: ArmParams, q: vec2<f32>, qd: vec2<f32>, tau: vec2<f32>) -> vec2<f32> {
    let tr = trig(q);
    let m = mass_matrix(p, tr);
    let rhs = tau - coriolis(p, tr, qd) * qd - gravity(p, tr);
    return solve2(m, rhs);
}

fn state_derivative(p: ArmParams, x: vec4<f32>, tau: vec2<f32>) -> vec4<f32> {
    let a = arm_accel(p, x.xy, x.zw, tau);
    return vec4<f32>(x.z, x.w, a.x, a.y);
}

// ---- src/trajectory.rs ----

fn reduce_angle(x: f32) -> f32 {
    return x - TWO_PI * round(x / TWO_PI);
}

struct Desired {
    y: vec2<f32>,
    yd: vec2<f32>,
}

fn desired(tr: Trajectory, t: f32) -> Desired {
    let a = vec2<f32>(reduce_angle(tr.omega.x * t + tr.phase.x), reduce_angle(tr.omega.y * t + tr.phase.y));
    let s = sin(a);
    let c = cos(a);
    return Desired(tr.offset + tr.amplitude * s, tr.amplitude * tr.omega * c);
}

fn disturbance(d: Disturbance, t: f32) -> vec2<f32> {
    let s = sin(reduce_angle(d.omega * t + d.phase));
    return d.constant + d.amplitude * s;
}

fn has_sine(d: Disturbance) -> bool {
    return d.amplitude.x != 0.0 || d.amplitude.y != 0.0;
}

// ---- src/noise.rs ----

fn pcg_hash(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn noise_hash(key: u32, arm: u32, trial: u32, step: u32, comp: u32) -> u32 {
    var h = pcg_hash(key ^ pcg_hash(arm));
    h = pcg_hash(h ^ trial);
    return pcg_hash(h ^ (step * 4u + comp));
}

fn gauss_from_hash(h: u32) -> f32 {
    let scale = 1.0 / 16777216.0;
    let u1 = f32((h >> 8u) + 1u) * scale;
    let u2 = f32(pcg_hash(h) >> 8u) * scale;
    let r = sqrt(-2.0 * log(u1));
    return -r * cos(TWO_PI * u2 - PI);
}

// ---- src/control.rs ----

fn u_model_torque(nom: ArmParams, q: vec2<f32>, qd: vec2<f32>, v: vec2<f32>, ua_hat: vec2<f32>) -> vec2<f32> {
    let tr = trig(q);
    return mass_matrix(nom, tr) * v + coriolis(nom, tr, qd) * qd + gravity(nom, tr) + ua_hat;
}

fn control_torque(kind: u32, nom: ArmParams, q: vec2<f32>, qd: vec2<f32>, v: vec2<f32>, ua_hat: vec2<f32>) -> vec2<f32> {
    if (kind == CONTROLLER_U_MODEL) {
        return u_model_torque(nom, q, qd, v, ua_hat);
    }
    return v;
}

// ---- src/law.rs ----

fn rectify_phi(t: f32, window: f32) -> f32 {
    if (window > 0.0 && t < window) {
        return 2.0 / window * (1.0 - t / window);
    }
    return 0.0;
}

// ---- src/rollout.rs ----

fn rk4_step(p: ArmParams, dist: Disturbance, x: vec4<f32>, u: vec2<f32>, t: f32, h: f32) -> vec4<f32> {
    let half = 0.5 * h;
    var ua0 = dist.constant;
    var ua1 = dist.constant;
    var ua2 = dist.constant;
    if (has_sine(dist)) {
        ua0 = disturbance(dist, t);
        ua1 = disturbance(dist, t + half);
        ua2 = disturbance(dist, t + h);
    }
    let k1 = state_derivative(p, x, u - ua0);
    let k2 = state_derivative(p, x + k1 * half, u - ua1);
    let k3 = state_derivative(p, x + k2 * half, u - ua1);
    let k4 = state_derivative(p, x + k3 * h, u - ua2);
    return x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
}

fn integrate_step(p: ArmParams, dist: Disturbance, x: vec4<f32>, u: vec2<f32>, t: f32, dt: f32, substeps: u32) -> vec4<f32> {
    let h = dt / f32(substeps);
    var y = x;
    for (var s = 0u; s < substeps; s++) {
        y = rk4_step(p, dist, y, u, t + f32(s) * h, h);
    }
    return y;
}

// abs(x) <= bound is false for NaN in IEEE arithmetic; the magnitude test is what a compiler
// that assumes no NaN still keeps.
fn state_ok(x: vec4<f32>, bound: f32) -> bool {
    return all(abs(x) <= vec4<f32>(bound));
}

struct MetricAcc {
    sup: vec2<f32>,
    sumsq: vec2<f32>,
    tail: vec2<f32>,
    last_bad: i32,
}

fn metric_observe(acc: ptr<function, MetricAcc>, n: u32, e: vec2<f32>, tail_start: u32, tol: f32) {
    let ae = abs(e);
    (*acc).sup = max((*acc).sup, ae);
    (*acc).sumsq += e * e;
    if (n >= tail_start) {
        (*acc).tail = max((*acc).tail, ae);
    }
    if (ae.x > tol || ae.y > tol) {
        (*acc).last_bad = i32(n);
    }
}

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
    let v = prev + rect;
    return StepOut(v, prev + kept + learn);
}

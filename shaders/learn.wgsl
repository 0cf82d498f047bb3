// The between-trial update of the classical ILC laws (law.kind = "pd", "gradient", "inverse",
// "norm-optimal"): one invocation per arm of a chunk, after the trial's last segment, learns
// the feedforward f_{j+1} in place in `stored` from the trial's measured error in `errs`
// (written by rollout.wgsl). Twin of src/physics/ilc.rs function for function (`q_filter`,
// `zero_phase`, the cascade's `start` and `push`, `pd_update`, `gradient_update`,
// `inverse_update`, `norm_optimal_update`) and of `Learner::update` in src/engine/learn.rs
// (`learn`); keep in sync. Concatenated after common.wgsl and rollout.wgsl (its bindings,
// group 0, are rollout.wgsl's); group 1 is this pass's own. Keep in sync with
// `learn_group_layout` in src/engine/gpu/pipeline.rs and `GpuLearn`, `GpuNoGain` in
// src/engine/gpu/types.rs.

// Keep in sync with QKind in src/physics/ilc.rs (`GpuLearn::q_kind`).
const Q_NONE: u32 = 0u;
const Q_ZERO_PHASE: u32 = 1u;
const Q_FIRST_ORDER: u32 = 2u;
// MAX_SECTIONS and MAX_PAD of src/physics/ilc.rs.
const MAX_SECTIONS: u32 = 4u;
const MAX_PAD: u32 = 27u;

// What every arm of the batch shares; GpuLearn on the host. Section s of the zero-phase
// Q-filter is (b0, b1, b2, a1) = coef[s] and (a2, zi0, zi1, _) = coef2[s].
struct Learn {
    lp: vec2<f32>,
    ld: vec2<f32>,
    forget: f32,
    // ilc.gradient_step or ilc.inverse_gain.
    beta: f32,
    dt: f32,
    steps: u32,
    q_kind: u32,
    n_sections: u32,
    pad: u32,
    alpha: f32,
    coef: array<vec4<f32>, 4>,
    coef2: array<vec4<f32>, 4>,
}

// One step of the norm-optimal gains of one joint; NoGain<f32> of src/physics/ilc.rs
// (`m` row-major), GpuNoGain on the host.
struct NoGain {
    m: vec4<f32>,
    k: vec2<f32>,
    g: vec2<f32>,
    b: vec2<f32>,
    _pad: vec2<f32>,
}

@group(1) @binding(0) var<uniform> lrn: Learn;
// Arm i's joint j at step n: tables[((arms[i].learn_table * 2 + j) * steps) + n].
@group(1) @binding(1) var<storage, read> tables: array<NoGain>;

// The arm being updated: its index in the chunk and its first element of `stored`.
var<private> arm_i: u32;
var<private> arm_row: u32;

// f[n] of the arm (two steps per element of `stored`, as rollout.wgsl stores them).
fn f_get(n: u32) -> vec2<f32> {
    let v = stored[arm_row + (n >> 1u) * chunk.pair_stride];
    if ((n & 1u) == 0u) {
        return v.xy;
    }
    return v.zw;
}

fn f_set(n: u32, x: vec2<f32>) {
    let j = arm_row + (n >> 1u) * chunk.pair_stride;
    var v = stored[j];
    if ((n & 1u) == 0u) {
        v = vec4<f32>(x, v.zw);
    } else {
        v = vec4<f32>(v.xy, x);
    }
    stored[j] = v;
}

fn e_get(n: u32) -> vec2<f32> {
    return errs[n * chunk.n_arms + arm_i];
}

fn e_set(n: u32, x: vec2<f32>) {
    errs[n * chunk.n_arms + arm_i] = x;
}

// ---- the Q-filter (src/physics/ilc.rs: Cascade, zero_phase, q_filter) ----

// The cascade's state, two words per section (transposed direct form II).
var<private> cz0: array<vec2<f32>, 4>;
var<private> cz1: array<vec2<f32>, 4>;
// The back padding: its inputs, then its forward outputs.
var<private> back: array<vec2<f32>, 27>;

// Cascade::start: the steady state for a constant input x0.
fn cascade_start(x0: vec2<f32>) {
    for (var s = 0u; s < MAX_SECTIONS; s += 1u) {
        cz0[s] = x0 * lrn.coef2[s].y;
        cz1[s] = x0 * lrn.coef2[s].z;
    }
}

// One section of Cascade::push.
fn section(s: u32, v: vec2<f32>) -> vec2<f32> {
    let c = lrn.coef[s];
    let a2 = lrn.coef2[s].x;
    let y = v * c.x + cz0[s];
    cz0[s] = v * c.y - y * c.w + cz1[s];
    cz1[s] = v * c.z - y * a2;
    return y;
}

// Cascade::push: one sample through every section. The sections are not a loop: llvmpipe
// counts the iterations of nested loops against its loop cap (src/engine/gpu/sizing.rs).
fn cascade_push(x: vec2<f32>) -> vec2<f32> {
    var v = section(0u, x);
    if (lrn.n_sections > 1u) {
        v = section(1u, v);
    }
    if (lrn.n_sections > 2u) {
        v = section(2u, v);
    }
    if (lrn.n_sections > 3u) {
        v = section(3u, v);
    }
    return v;
}

fn zero_phase() {
    let s = lrn.steps;
    let p = lrn.pad;
    let x_last = f_get(s - 1u);
    let x0 = f_get(0u);
    for (var k = 0u; k < p; k += 1u) {
        back[k] = x_last * 2.0 - f_get(s - 2u - k);
    }
    // Forward: the front padding (outputs dropped), the trial, the back padding.
    cascade_start(x0 * 2.0 - f_get(p));
    for (var i = 0u; i < p; i += 1u) {
        cascade_push(x0 * 2.0 - f_get(p - i));
    }
    for (var n = 0u; n < s; n += 1u) {
        f_set(n, cascade_push(f_get(n)));
    }
    for (var k = 0u; k < p; k += 1u) {
        back[k] = cascade_push(back[k]);
    }
    // Backward, from the steady state of the last forward output.
    var last = f_get(s - 1u);
    if (p > 0u) {
        last = back[p - 1u];
    }
    cascade_start(last);
    for (var k = p; k > 0u; k -= 1u) {
        cascade_push(back[k - 1u]);
    }
    for (var n = s; n > 0u; n -= 1u) {
        f_set(n - 1u, cascade_push(f_get(n - 1u)));
    }
}

fn q_filter() {
    if (lrn.q_kind == Q_FIRST_ORDER) {
        let alpha = lrn.alpha;
        let beta = 1.0 - lrn.alpha;
        var y = f_get(0u);
        for (var n = 0u; n < lrn.steps; n += 1u) {
            y = y * alpha + f_get(n) * beta;
            f_set(n, y);
        }
    } else if (lrn.q_kind == Q_ZERO_PHASE) {
        zero_phase();
    }
}

// ---- the laws (src/physics/ilc.rs) ----

// The nominal closed loop of both joints (Loop): Ā row-major, one component per joint, and B.
struct Loop {
    a0: vec2<f32>,
    a1: vec2<f32>,
    a2: vec2<f32>,
    a3: vec2<f32>,
    b0: f32,
    b1: f32,
}

fn loop_new(kp: vec2<f32>, kd: vec2<f32>, dt: f32) -> Loop {
    let b0 = 0.5 * dt * dt;
    let b1 = dt;
    return Loop(vec2<f32>(1.0) - kp * b0, vec2<f32>(dt) - kd * b0, -(kp * b1), vec2<f32>(1.0) - kd * b1, b0, b1);
}

fn pd_update() {
    for (var n = 0u; n < lrn.steps; n += 1u) {
        let en = e_get(n + 1u);
        let de = (en - e_get(n)) / lrn.dt;
        f_set(n, f_get(n) * lrn.forget + lrn.lp * en + lrn.ld * de);
    }
    q_filter();
}

fn gradient_update(l: Loop) {
    var mu0 = vec2<f32>(0.0);
    var mu1 = vec2<f32>(0.0);
    for (var n = lrn.steps; n > 0u; n -= 1u) {
        // Loop::adjoint: Āᵀ μ + Cᵀ ε[n − 1].
        let m0 = l.a0 * mu0 + l.a2 * mu1 + e_get(n);
        let m1 = l.a1 * mu0 + l.a3 * mu1;
        mu0 = m0;
        mu1 = m1;
        f_set(n - 1u, f_get(n - 1u) + (mu0 * l.b0 + mu1 * l.b1) * lrn.beta);
    }
}

fn inverse_update(l: Loop) {
    var z0 = vec2<f32>(0.0);
    var z1 = vec2<f32>(0.0);
    for (var n = 0u; n < lrn.steps; n += 1u) {
        // Loop::step with no input.
        let free0 = l.a0 * z0 + l.a1 * z1;
        let free1 = l.a2 * z0 + l.a3 * z1;
        let d = (e_get(n + 1u) - free0) / l.b0;
        z0 = free0 + d * l.b0;
        z1 = free1 + d * l.b1;
        f_set(n, f_get(n) + d * lrn.beta);
    }
    q_filter();
}

// Both joints' gains at step n (joint_pair).
struct Gains {
    m0: vec2<f32>,
    m1: vec2<f32>,
    m2: vec2<f32>,
    m3: vec2<f32>,
    k0: vec2<f32>,
    k1: vec2<f32>,
    g0: vec2<f32>,
    g1: vec2<f32>,
    b0: vec2<f32>,
    b1: vec2<f32>,
}

fn gains(table: u32, n: u32) -> Gains {
    let s = lrn.steps;
    let a = tables[(table * 2u) * s + n];
    let b = tables[(table * 2u + 1u) * s + n];
    return Gains(
        vec2<f32>(a.m.x, b.m.x), vec2<f32>(a.m.y, b.m.y), vec2<f32>(a.m.z, b.m.z), vec2<f32>(a.m.w, b.m.w),
        vec2<f32>(a.k.x, b.k.x), vec2<f32>(a.k.y, b.k.y),
        vec2<f32>(a.g.x, b.g.x), vec2<f32>(a.g.y, b.g.y),
        vec2<f32>(a.b.x, b.b.x), vec2<f32>(a.b.y, b.b.y),
    );
}

fn norm_optimal_update(table: u32) {
    let s = lrn.steps;
    var sg0 = e_get(s);
    var sg1 = vec2<f32>(0.0);
    for (var n = s; n > 0u; n -= 1u) {
        let t = gains(table, n - 1u);
        let uff = t.g0 * sg0 + t.g1 * sg1;
        if (n > 1u) {
            let s0 = t.m0 * sg0 + t.m2 * sg1 + e_get(n - 1u);
            let s1 = t.m1 * sg0 + t.m3 * sg1;
            sg0 = s0;
            sg1 = s1;
        }
        e_set(n, uff);
    }
    var x0 = vec2<f32>(0.0);
    var x1 = vec2<f32>(0.0);
    for (var n = 0u; n < s; n += 1u) {
        let t = gains(table, n);
        let uff = e_get(n + 1u);
        f_set(n, f_get(n) + uff - t.k0 * x0 - t.k1 * x1);
        let y0 = t.m0 * x0 + t.m1 * x1 + t.b0 * uff;
        let y1 = t.m2 * x0 + t.m3 * x1 + t.b1 * uff;
        x0 = y0;
        x1 = y1;
    }
}

// Learner::update: arm gid.x of the chunk, if its trial finished (a diverged arm learns
// nothing; it runs no more trials).
@compute @workgroup_size(WORKGROUP_SIZE)
fn learn(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= chunk.n_arms) {
        return;
    }
    if (states[gid.x].status != STATUS_DONE) {
        return;
    }
    arm_i = gid.x;
    arm_row = gid.x * chunk.arm_stride;
    let a = arms[gid.x];
    let l = loop_new(a.gamma_p, a.gamma_d, lrn.dt);
    if (LAW == LAW_PD) {
        pd_update();
    } else if (LAW == LAW_GRADIENT) {
        gradient_update(l);
    } else if (LAW == LAW_INVERSE) {
        inverse_update(l);
    } else if (LAW == LAW_NORM_OPTIMAL) {
        norm_optimal_update(a.learn_table);
    }
}

// The rollout stage: each invocation runs control steps [seg.n0, seg.n1) of one trial of one
// arm (arm g), or with PAIR of two arms in lockstep (arms g and g + chunk.lanes). Twin of
// `rollout_trial` in src/rollout.rs (`arm_step` is its loop body; the host splits the trial into
// segments and finishes the metrics with `metric_finish`). Two independent arms per invocation
// give the compiler two dependency chains to interleave, which pays on a CPU device (lavapipe);
// on a GPU one arm per invocation keeps more invocations in flight. Concatenated after
// common.wgsl.
//
// Bindings: keep in sync with `bind_group_layout` in src/engine/gpu/mod.rs.

// Pipeline constants: the host compiles one pipeline per combination in use, so that code a
// configuration does not need is not even compiled (lavapipe runs both sides of every branch
// that is not known at compile time). Keep in sync with `PipelineKey` in src/engine/gpu/mod.rs.
override CONTROLLER: u32 = CONTROLLER_U_MODEL;
override LAW: u32 = LAW_CURRENT;
override KEEP_RECTIFY: bool = true;
// Some arm of the batch has measurement noise (arms without it add exactly 0).
override NOISY: bool = false;
// Some arm of the batch has a sinusoidal disturbance (arms without it add exactly 0).
override DIST_SINE: bool = false;
// Two arms per invocation (the host sets chunk.lanes = ceil(n_arms / 2) then, else n_arms).
override PAIR: bool = false;

@group(0) @binding(0) var<uniform> sim: Sim;
@group(0) @binding(1) var<uniform> seg: Segment;
@group(0) @binding(2) var<uniform> chunk: Chunk;
@group(0) @binding(3) var<storage, read> arms: array<ArmSetup>;
@group(0) @binding(4) var<storage, read> inputs: array<TrialInput>;
@group(0) @binding(5) var<storage, read_write> states: array<ArmState>;
// The stored command v_{j-1}(t_n) of arm i at stored[i * chunk.arm_stride + n * chunk.step_stride]
// (arm-major or step-major, as the host chose for the device); updated in place.
@group(0) @binding(6) var<storage, read_write> stored: array<vec2<f32>>;

// Per-arm loop state of `rollout`.
struct Lane {
    // The arm's index in the chunk; whether it exists (the last invocation's second arm may
    // not) and has not diverged.
    i: u32,
    valid: bool,
    alive: bool,
    x: vec4<f32>,
    acc: MetricAcc,
    // The stored command of the next step, read one step ahead.
    prev_next: vec2<f32>,
    row: u32,
}

fn lane_start(i: u32) -> Lane {
    var l: Lane;
    l.i = min(i, chunk.n_arms - 1u);
    l.valid = i < chunk.n_arms;
    let st = states[l.i];
    // A diverged arm does no more work, in this trial or any later one.
    l.alive = l.valid && st.status != STATUS_DIVERGED;
    if (seg.n0 == 0u) {
        l.x = inputs[l.i].x0;
        l.acc = MetricAcc(vec2<f32>(0.0), vec2<f32>(0.0), vec2<f32>(0.0), -1);
    } else {
        l.x = st.x;
        l.acc = MetricAcc(st.sup, st.sumsq, st.tail, st.last_bad);
    }
    l.row = l.i * chunk.arm_stride;
    l.prev_next = stored[l.row + seg.n0 * chunk.step_stride];
    return l;
}

// One control step n of one arm: the loop body of `rollout_trial`. A diverged lane keeps its
// last state and writes nothing.
fn arm_step(l: ptr<function, Lane>, a: ArmSetup, inp: TrialInput, n: u32) {
    let prev = (*l).prev_next;
    (*l).prev_next = stored[(*l).row + min(n + 1u, seg.n1 - 1u) * chunk.step_stride];
    let t = f32(n) * sim.dt;
    let x = (*l).x;
    let d = desired(a.traj, t);
    let q = x.xy;
    let qd = x.zw;
    let e_true = d.y - q;
    var acc = (*l).acc;
    metric_observe(&acc, n, e_true, sim.tail_start, sim.tol);
    // The measurement the controller sees.
    var qm = q;
    var qdm = qd;
    if (NOISY) {
        let g0 = gauss_from_hash(noise_hash(sim.noise_key, a.sample, seg.trial, n, 0u));
        let g1 = gauss_from_hash(noise_hash(sim.noise_key, a.sample, seg.trial, n, 1u));
        let g2 = gauss_from_hash(noise_hash(sim.noise_key, a.sample, seg.trial, n, 2u));
        let g3 = gauss_from_hash(noise_hash(sim.noise_key, a.sample, seg.trial, n, 3u));
        qm = q + vec2<f32>(g0, g1) * a.noise_q;
        qdm = qd + vec2<f32>(g2, g3) * a.noise_qd;
    }
    let e = d.y - qm;
    let ed = d.yd - qdm;
    let learn = a.gamma_p * e + a.gamma_d * ed;
    let rect = inp.rect * rectify_phi(t, inp.window);
    let out = control_step(LAW, KEEP_RECTIFY, prev, learn, rect);
    // trig(q) serves the plant's first RK4 stage, and the controller too when there is
    // no noise (then qm = q).
    let tr = trig(q);
    var trm = tr;
    if (NOISY) {
        trm = trig(qm);
    }
    let u = control_torque(CONTROLLER, a.nominal, trm, qdm, out.v, a.ua_hat);
    let xn = integrate_step(a.plant, a.dist, x, tr, u, t, sim.dt, sim.substeps, DIST_SINE);
    if ((*l).alive) {
        stored[(*l).row + n * chunk.step_stride] = out.next;
        (*l).acc = acc;
        if (state_ok(xn, sim.bound)) {
            (*l).x = xn;
        } else {
            (*l).alive = false;
        }
    }
}

// Writes a lane's state back after the segment.
fn lane_finish(l: ptr<function, Lane>, a: ArmSetup) {
    if (!(*l).valid) {
        return;
    }
    var st = states[(*l).i];
    if (st.status == STATUS_DIVERGED) {
        return;
    }
    if (!(*l).alive) {
        st.status = STATUS_DIVERGED;
        states[(*l).i] = st;
        return;
    }
    st.status = STATUS_RUNNING;
    let x = (*l).x;
    var acc = (*l).acc;
    if (seg.n1 == sim.steps) {
        let t_end = f32(sim.steps) * sim.dt;
        let d = desired(a.traj, t_end);
        let e_end = d.y - x.xy;
        metric_observe(&acc, sim.steps, e_end, sim.tail_start, sim.tol);
        st.end = abs(e_end);
        st.status = STATUS_DONE;
    }
    st.x = x;
    st.sup = acc.sup;
    st.sumsq = acc.sumsq;
    st.tail = acc.tail;
    st.last_bad = acc.last_bad;
    states[(*l).i] = st;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn rollout(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= chunk.lanes) {
        return;
    }
    var la = lane_start(gid.x);
    let aa = arms[la.i];
    let ia = inputs[la.i];
    // Without PAIR the second lane is compiled out (and would be invalid anyway).
    var lb = la;
    lb.valid = false;
    lb.alive = false;
    var ab = aa;
    var ib = ia;
    if (PAIR) {
        lb = lane_start(gid.x + chunk.lanes);
        ab = arms[lb.i];
        ib = inputs[lb.i];
    }
    for (var n = seg.n0; n < seg.n1; n++) {
        if (!la.alive && !lb.alive) {
            break;
        }
        arm_step(&la, aa, ia, n);
        if (PAIR) {
            arm_step(&lb, ab, ib, n);
        }
    }
    lane_finish(&la, aa);
    if (PAIR) {
        lane_finish(&lb, ab);
    }
}

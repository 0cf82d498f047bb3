// The rollout stage: each invocation runs control steps [seg.n0, seg.n1) of one trial of one
// arm (arm g), or with PAIR of two arms in lockstep (arms g and g + chunk.lanes). Twin of
// `rollout_trial` in src/physics/rollout.rs (`arm_step` is its loop body; the host splits the trial into
// segments and finishes the metrics with `metric_finish`). The loop runs two control steps per
// iteration, which share one load and one store of the stored command (see `stored`). One arm
// per invocation is the default everywhere (src/engine/gpu/mod.rs,
// `default_arms_per_invocation`); PAIR gives the compiler two independent dependency chains to
// interleave, which may pay on some CPU adapter. Concatenated after common.wgsl.
//
// Bindings: keep in sync with `bind_group_layout` in src/engine/gpu/mod.rs.

// Pipeline constants: the host compiles one pipeline per combination in use, so that code a
// configuration does not need is not even compiled (lavapipe runs both sides of every branch
// that is not known at compile time). Keep in sync with `PipelineKey` in src/engine/gpu/mod.rs.
override CONTROLLER: u32 = CONTROLLER_U_MODEL;
override LAW: u32 = LAW_CURRENT;
override KEEP_RECTIFY: bool = true;
// law.pulse: PULSE_SAMPLED or PULSE_AVERAGED (Pulse::code()).
override PULSE: u32 = PULSE_SAMPLED;
// Some arm of the batch has measurement noise (arms without it add exactly 0).
override NOISY: bool = false;
// Some arm of the batch has a sinusoidal disturbance (arms without it add exactly 0).
override DIST_SINE: bool = false;
// Two arms per invocation (the host sets chunk.lanes = ceil(n_arms / 2) then, else n_arms).
override PAIR: bool = false;
// RK4 substeps per control step (sim.substeps): a compile-time trip count for
// `integrate_step`'s loop.
override SUBSTEPS: u32 = 1u;

@group(0) @binding(0) var<uniform> sim: Sim;
@group(0) @binding(1) var<uniform> seg: Segment;
@group(0) @binding(2) var<uniform> chunk: Chunk;
@group(0) @binding(3) var<storage, read> arms: array<ArmSetup>;
@group(0) @binding(4) var<storage, read> inputs: array<TrialInput>;
@group(0) @binding(5) var<storage, read_write> states: array<ArmState>;
// The stored command, updated in place: element p of arm i, at
// stored[i * chunk.arm_stride + p * chunk.pair_stride], holds v_{j-1} at steps 2p (xy) and
// 2p + 1 (zw). Two steps per element halve the loads and stores, which lavapipe performs lane
// by lane. Segments start at even steps (the host keeps them so).
@group(0) @binding(6) var<storage, read_write> stored: array<vec4<f32>>;
// A classical law (LAW >= LAW_PD): the measured error e_j[n] of every sample n = 0..S of the
// trial, of arm i at errs[n * chunk.n_arms + i], which the between-trial update reads
// (learn.wgsl); a placeholder of one element otherwise. Twin of `errs` in `rollout_lanes`.
@group(0) @binding(7) var<storage, read_write> errs: array<vec2<f32>>;

// The uniforms the step loop reads, copied once per invocation: read inside a loop that also
// writes a storage buffer, lavapipe gathers a uniform lane by lane at every use.
struct Uniforms {
    dt: f32,
    tol: f32,
    bound: f32,
    noise_key: u32,
    tail_start: u32,
    n1: u32,
    trial: u32,
    pair_stride: u32,
}
var<private> un: Uniforms;

// Per-arm loop state of `rollout`.
struct Lane {
    // The arm's index in the chunk; whether it exists (the last invocation's second arm may
    // not) and has not diverged.
    i: u32,
    valid: bool,
    alive: bool,
    // Whether the arm's state carries the previous segment's stamp (Segment.stamp); if not, the
    // lane does nothing and leaves the stale stamp for the host to see.
    chained: bool,
    x: vec4<f32>,
    acc: MetricAcc,
    // Index of the arm's element 0 in `stored`.
    row: u32,
}

fn lane_start(i: u32) -> Lane {
    var l: Lane;
    l.i = min(i, chunk.n_arms - 1u);
    l.valid = i < chunk.n_arms;
    let st = states[l.i];
    l.chained = st.stamp + 1u == seg.stamp || (st.stamp == 0u && seg.n0 == 0u && seg.trial == 0u);
    // A diverged arm does no more work, in this trial or any later one.
    l.alive = l.valid && l.chained && st.status != STATUS_DIVERGED;
    if (seg.n0 == 0u) {
        l.x = inputs[l.i].x0;
        l.acc = MetricAcc(vec2<f32>(0.0), vec2<f32>(0.0), vec2<f32>(0.0), -1);
    } else {
        l.x = st.x;
        l.acc = MetricAcc(st.sup, st.sumsq, st.tail, st.last_bad);
    }
    l.row = l.i * chunk.arm_stride;
    return l;
}

// One control step n of one arm, from its stored command `prev` = v_{j-1}(t_n): the loop body
// of `rollout_trial`. Returns the command to store, v_j(t_n). With `on` false (the step past
// the segment's end when it is odd) or a diverged lane, the lane keeps its state and `prev`
// is returned unchanged.
fn arm_step(l: ptr<function, Lane>, a: ArmSetup, inp: TrialInput, n: u32, prev: vec2<f32>, on: bool) -> vec2<f32> {
    let t = f32(n) * un.dt;
    let x = (*l).x;
    let d = desired(a.traj, t);
    let q = x.xy;
    let qd = x.zw;
    let e_true = d.y - q;
    var acc = (*l).acc;
    metric_observe(&acc, n, e_true, un.tail_start, un.tol);
    // The measurement the controller sees.
    var qm = q;
    var qdm = qd;
    if (NOISY) {
        let g = noise_sample(un.noise_key, a.sample, un.trial, n);
        qm = q + g.xy * a.noise_q;
        qdm = qd + g.zw * a.noise_qd;
    }
    let e = d.y - qm;
    let ed = d.yd - qdm;
    if (LAW >= LAW_PD && (*l).alive && on) {
        errs[n * chunk.n_arms + (*l).i] = e;
    }
    let learn = a.gamma_p * e + a.gamma_d * ed;
    let rect = inp.rect * rectify_pulse(PULSE, t, un.dt, inp.window);
    let out = control_step(LAW, KEEP_RECTIFY, prev, learn, rect);
    // trig(q) serves the plant's first RK4 stage, and the controller too when there is
    // no noise (then qm = q).
    let tr = trig(q);
    var trm = tr;
    if (NOISY) {
        trm = trig(qm);
    }
    let u = control_torque(CONTROLLER, a.nominal, trm, qdm, out.v, a.ua_hat);
    let xn = integrate_step(a.plant, a.dist, x, tr, u, t, un.dt, SUBSTEPS, DIST_SINE);
    var next = prev;
    if ((*l).alive && on) {
        next = out.next;
        (*l).acc = acc;
        if (state_ok(xn, un.bound)) {
            (*l).x = xn;
        } else {
            (*l).alive = false;
        }
    }
    return next;
}

// Writes a lane's state back after the segment, stamped with the segment's stamp; a lane that
// is not chained writes nothing. Metrics that are not finite (on bit patterns) mark the arm
// diverged, as the host's twin does.
fn lane_finish(l: ptr<function, Lane>, a: ArmSetup) {
    if (!(*l).valid || !(*l).chained) {
        return;
    }
    var st = states[(*l).i];
    st.stamp = seg.stamp;
    if (st.status == STATUS_DIVERGED) {
        states[(*l).i] = st;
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
        st.end = bitcast<vec2<f32>>(abs_bits2(e_end));
        st.status = STATUS_DONE;
        if (LAW >= LAW_PD) {
            // The error measured at T, as at every step: the classical laws' last ε.
            var qm = x.xy;
            if (NOISY) {
                let g = noise_sample(sim.noise_key, a.sample, seg.trial, sim.steps);
                qm = x.xy + g.xy * a.noise_q;
            }
            errs[sim.steps * chunk.n_arms + (*l).i] = d.y - qm;
        }
        if (!(finite2(acc.sup) && finite2(acc.sumsq) && finite2(acc.tail) && finite2(st.end))) {
            st.status = STATUS_DIVERGED;
        }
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
    un = Uniforms(sim.dt, sim.tol, sim.bound, sim.noise_key, sim.tail_start, seg.n1, seg.trial, chunk.pair_stride);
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
    // Steps n and n + 1 per iteration (seg.n0 is even); the second is off past an odd end.
    for (var n = seg.n0; n < un.n1; n += 2u) {
        if (!la.alive && !lb.alive) {
            break;
        }
        let second = n + 1u < un.n1;
        let p = n / 2u;
        // A lane that has diverged writes nothing.
        let write_a = la.alive;
        let ja = la.row + p * un.pair_stride;
        let va = stored[ja];
        var write_b = false;
        var jb = ja;
        var vb = va;
        if (PAIR) {
            write_b = lb.alive;
            jb = lb.row + p * un.pair_stride;
            vb = stored[jb];
        }
        // Steps interleaved across the two arms: two independent dependency chains.
        let na0 = arm_step(&la, aa, ia, n, va.xy, true);
        var nb0 = vb.xy;
        if (PAIR) {
            nb0 = arm_step(&lb, ab, ib, n, vb.xy, true);
        }
        let na1 = arm_step(&la, aa, ia, n + 1u, va.zw, second);
        var nb1 = vb.zw;
        if (PAIR) {
            nb1 = arm_step(&lb, ab, ib, n + 1u, vb.zw, second);
        }
        if (write_a) {
            stored[ja] = vec4<f32>(na0, na1);
        }
        if (PAIR && write_b) {
            stored[jb] = vec4<f32>(nb0, nb1);
        }
    }
    lane_finish(&la, aa);
    if (PAIR) {
        lane_finish(&lb, ab);
    }
}

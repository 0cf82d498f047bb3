// The rollout stage: one invocation runs control steps [seg.n0, seg.n1) of one trial of one
// arm. Twin of `rollout_trial` in src/rollout.rs (the host splits the trial into segments and
// finishes the metrics with `metric_finish`). Concatenated after common.wgsl by the host.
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

@group(0) @binding(0) var<uniform> sim: Sim;
@group(0) @binding(1) var<uniform> seg: Segment;
@group(0) @binding(2) var<uniform> chunk: Chunk;
@group(0) @binding(3) var<storage, read> arms: array<ArmSetup>;
@group(0) @binding(4) var<storage, read> inputs: array<TrialInput>;
@group(0) @binding(5) var<storage, read_write> states: array<ArmState>;
// The stored command v_{j-1}(t_n) of arm i at stored[i * chunk.arm_stride + n * chunk.step_stride]
// (arm-major or step-major, as the host chose for the device); updated in place.
@group(0) @binding(6) var<storage, read_write> stored: array<vec2<f32>>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn rollout(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= chunk.n_arms) {
        return;
    }
    var st = states[i];
    // A diverged arm does no more work, in this trial or any later one.
    if (st.status == STATUS_DIVERGED) {
        return;
    }
    let inp = inputs[i];
    var acc: MetricAcc;
    if (seg.n0 == 0u) {
        st.x = inp.x0;
        acc = MetricAcc(vec2<f32>(0.0), vec2<f32>(0.0), vec2<f32>(0.0), -1);
        st.status = STATUS_RUNNING;
    } else {
        acc = MetricAcc(st.sup, st.sumsq, st.tail, st.last_bad);
    }
    let a = arms[i];
    let dt = sim.dt;
    var x = st.x;
    // The stored command is read one step ahead: on lavapipe (and any latency-bound device) the
    // load then overlaps a whole step of arithmetic instead of stalling it.
    let row = i * chunk.arm_stride;
    var prev_next = stored[row + seg.n0 * chunk.step_stride];
    for (var n = seg.n0; n < seg.n1; n++) {
        let prev = prev_next;
        prev_next = stored[row + min(n + 1u, seg.n1 - 1u) * chunk.step_stride];
        let t = f32(n) * dt;
        let d = desired(a.traj, t);
        let q = x.xy;
        let qd = x.zw;
        let e_true = d.y - q;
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
        stored[row + n * chunk.step_stride] = out.next;
        // trig(q) serves the plant's first RK4 stage, and the controller too when there is
        // no noise (then qm = q).
        let tr = trig(q);
        var trm = tr;
        if (NOISY) {
            trm = trig(qm);
        }
        let u = control_torque_at(CONTROLLER, a.nominal, trm, qdm, out.v, a.ua_hat);
        x = integrate_step_at(a.plant, a.dist, x, tr, u, t, dt, sim.substeps, DIST_SINE);
        if (!state_ok(x, sim.bound)) {
            st.status = STATUS_DIVERGED;
            states[i] = st;
            return;
        }
    }
    if (seg.n1 == sim.steps) {
        let t_end = f32(sim.steps) * dt;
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
    states[i] = st;
}

//! One-dispatch probes of the adapter's arithmetic, on the engine's device: the shader's own
//! functions of `shaders/common.wgsl` (Philox, Box–Muller, `sin_cos`) on given inputs, so that
//! tests compare them with their Rust twins on the real adapter, and the numerics that WGSL
//! leaves to the implementation (`log` near 1, whether `fma` and `a * b + c` fuse), which
//! `ilcsweep devices` and `scripts/device-check.sh` print.

use super::adapter::{one_line, take_errors, GpuError};
use super::engine::GpuEngine;
use super::pipeline::SHADER_COMMON;

/// The probe entry points, appended to `shaders/common.wgsl`. Each reads words from `pin` and
/// writes words to `pout`; `n` items, one invocation each.
const PROBE_WGSL: &str = r#"
@group(0) @binding(0) var<storage, read> pin: array<u32>;
@group(0) @binding(1) var<storage, read_write> pout: array<u32>;

// 6 words in (counter, key), 4 out.
@compute @workgroup_size(64)
fn probe_philox(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if (i >= arrayLength(&pin) / 6u) {
        return;
    }
    let b = i * 6u;
    let r = philox4x32_10(vec4<u32>(pin[b], pin[b + 1u], pin[b + 2u], pin[b + 3u]), vec2<u32>(pin[b + 4u], pin[b + 5u]));
    pout[i * 4u] = r.x;
    pout[i * 4u + 1u] = r.y;
    pout[i * 4u + 2u] = r.z;
    pout[i * 4u + 3u] = r.w;
}

// 2 words in, 2 f32 out.
@compute @workgroup_size(64)
fn probe_gauss(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if (i >= arrayLength(&pin) / 2u) {
        return;
    }
    let r = gauss_pair(pin[2u * i], pin[2u * i + 1u]);
    pout[2u * i] = bitcast<u32>(r.x);
    pout[2u * i + 1u] = bitcast<u32>(r.y);
}

// 1 f32 in, (sin, cos) out.
@compute @workgroup_size(64)
fn probe_sin_cos(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if (i >= arrayLength(&pin)) {
        return;
    }
    let sc = sin_cos(vec2<f32>(bitcast<f32>(pin[i]), 0.0));
    pout[2u * i] = bitcast<u32>(sc.x);
    pout[2u * i + 1u] = bitcast<u32>(sc.z);
}

// 3 f32 in (a, b, c), 3 out: fma(a, b, c), a * b + c, log(a).
@compute @workgroup_size(64)
fn probe_arith(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if (i >= arrayLength(&pin) / 3u) {
        return;
    }
    let a = bitcast<f32>(pin[3u * i]);
    let b = bitcast<f32>(pin[3u * i + 1u]);
    let c = bitcast<f32>(pin[3u * i + 2u]);
    pout[3u * i] = bitcast<u32>(fma(a, b, c));
    pout[3u * i + 1u] = bitcast<u32>(a * b + c);
    pout[3u * i + 2u] = bitcast<u32>(log(a));
}
"#;

/// Which probe to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Probe {
    /// `philox4x32_10`: 6 words in per item (counter, key), 4 out.
    Philox,
    /// `gauss_pair`: 2 words in, 2 f32 out.
    Gauss,
    /// `sin_cos`: 1 f32 in, (sin, cos) out.
    SinCos,
    /// `fma(a, b, c)`, `a * b + c`, `log(a)`: 3 f32 in, 3 out.
    Arith,
}

impl Probe {
    fn entry(self) -> &'static str {
        match self {
            Probe::Philox => "probe_philox",
            Probe::Gauss => "probe_gauss",
            Probe::SinCos => "probe_sin_cos",
            Probe::Arith => "probe_arith",
        }
    }

    /// (words in, words out) per item.
    fn words(self) -> (usize, usize) {
        match self {
            Probe::Philox => (6, 4),
            Probe::Gauss => (2, 2),
            Probe::SinCos => (1, 2),
            Probe::Arith => (3, 3),
        }
    }
}

/// What `ilcsweep devices` reports of an adapter's arithmetic.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Numerics {
    /// `log(1 − k·2^-24)` for k = 1..=8 (exact: about −k·5.96e-8; WGSL allows 2^-21 = 4.8e-7
    /// absolute, so a positive value is allowed, and is why Box–Muller clamps its radicand).
    pub log_near_one: Vec<(u32, f32)>,
    /// Whether the builtin `fma` rounded once.
    pub fma_fused: bool,
    /// Whether the compiler contracted `a * b + c` into a fused multiply-add.
    pub mul_add_contracted: bool,
}

impl GpuEngine {
    /// Runs `probe` on `input` (a whole number of items) and returns its output words.
    pub fn probe(&self, probe: Probe, input: &[u32]) -> Result<Vec<u32>, GpuError> {
        let (win, wout) = probe.words();
        let items = input.len() / win;
        if items == 0 || !input.len().is_multiple_of(win) {
            return Err(GpuError::Lost(format!(
                "probe {probe:?}: {} input words is not a whole number of items",
                input.len()
            )));
        }
        let d = self.device();
        let scope = d.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = d.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("probe.wgsl"),
            source: wgpu::ShaderSource::Wgsl(format!("{SHADER_COMMON}\n{PROBE_WGSL}").into()),
        });
        let pipeline = d.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("probe"),
            layout: None,
            module: &module,
            entry_point: Some(probe.entry()),
            compilation_options: Default::default(),
            cache: None,
        });
        use wgpu::util::DeviceExt;
        let pin = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("probe in"),
            contents: bytemuck::cast_slice(input),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let out_bytes = (items * wout * 4) as u64;
        let buf = |label, usage| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: out_bytes,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        let pout = buf("probe out", U::STORAGE | U::COPY_SRC);
        let read = buf("probe read", U::MAP_READ | U::COPY_DST);
        let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("probe"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                super::pipeline::entry(0, &pin),
                super::pipeline::entry(1, &pout),
            ],
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Lost(format!(
                "probe: {}",
                one_line(&e.to_string())
            )));
        }
        let mut enc = d.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups((items as u32).div_ceil(64), 1, 1);
        }
        enc.copy_buffer_to_buffer(&pout, 0, &read, 0, out_bytes);
        self.queue().submit([enc.finish()]);
        let slice = read.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        d.poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Lost(one_line(&e.to_string())))?;
        take_errors(self.error_list())?;
        rx.recv()
            .map_err(|e| GpuError::Lost(e.to_string()))?
            .map_err(|e| GpuError::Lost(format!("probe readback failed: {e}")))?;
        let view = slice
            .get_mapped_range()
            .map_err(|e| GpuError::Lost(format!("probe readback failed: {e}")))?;
        Ok(bytemuck::cast_slice(&view).to_vec())
    }

    /// The adapter's `log` near 1 and whether it fuses multiply-adds ([`Numerics`]).
    pub fn numerics(&self) -> Result<Numerics, GpuError> {
        // a = b = 1 + 2^-12, c = -(1 + 2^-11): a·b = 1 + 2^-11 + 2^-24 exactly, which rounds
        // (a tie, to even) to 1 + 2^-11: fused 2^-24, unfused 0.
        // And a = 1 + 2^-23, b = 1 - 2^-23, c = -1: a·b = 1 - 2^-46 rounds to 1: fused -2^-46.
        let a = 1.0f32 + f32::powi(2.0, -12);
        let c = -(1.0f32 + f32::powi(2.0, -11));
        let (a2, b2) = (1.0f32 + f32::EPSILON, 1.0f32 - f32::EPSILON);
        let mut input = vec![a.to_bits(), a.to_bits(), c.to_bits()];
        input.extend([a2.to_bits(), b2.to_bits(), (-1.0f32).to_bits()]);
        let ks: Vec<u32> = (1..=8).collect();
        for &k in &ks {
            let u = 1.0f32 - k as f32 * f32::powi(2.0, -24);
            input.extend([u.to_bits(), 0, 0]);
        }
        let out = self.probe(Probe::Arith, &input)?;
        let f = |w: u32| f32::from_bits(w);
        Ok(Numerics {
            log_near_one: ks
                .iter()
                .enumerate()
                .map(|(i, &k)| (k, f(out[3 * (i + 2) + 2])))
                .collect(),
            fma_fused: f(out[0]) != 0.0 || f(out[3]) != 0.0,
            mul_add_contracted: f(out[1]) != 0.0 || f(out[4]) != 0.0,
        })
    }
}

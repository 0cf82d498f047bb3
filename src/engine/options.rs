//! The engine settings, [`EngineOptions`]: the one struct every engine is opened with, resolved
//! once at the top (the command line's `EngineArgs`; a binding builds the same) by
//! [`EngineOptions::resolve`] from, in this order, flags, the `[engine]` config table and the
//! environment variables of docs/gpu.md ("Environment variables"). The environment comes in as a
//! function, so that nothing below this reads a variable itself.
//!
//! Only the Vulkan loader's own switches stay where they act: `WGPU_BACKEND` (which backends the
//! wgpu instance asks for) and `NODEVICE_SELECT`/`MESA_VK_DEVICE_SELECT`/`DRI_PRIME` (whether to
//! quiet Mesa's device-select layer) are read, and `NODEVICE_SELECT` set, by
//! [`gpu::instance`](crate::engine::gpu::instance), since the loader itself reads them from the
//! process environment.

use crate::engine::gpu::types::CommandLayout;
use crate::setup::config::{ConfigError, EngineConfig};

/// Which engine runs the arms: the user's choice (`--backend`). Where the arms then ran is the
/// engine's [`EngineKind`](crate::engine::EngineKind).
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Backend {
    /// The GPU when an adapter is found, otherwise the CPU engine.
    #[default]
    Auto,
    /// The GPU engine (wgpu); an error if no adapter is found.
    Gpu,
    /// The f64 CPU engine, several arms per thread in SIMD lanes (same results as `cpu-scalar`).
    Cpu,
    /// The f64 CPU reference engine, one arm per thread in scalar code (the readable reference).
    CpuScalar,
}

impl Backend {
    /// The name `--backend` takes (and `bench --engines`, `bench --json`).
    pub fn name(self) -> &'static str {
        match self {
            Backend::Auto => "auto",
            Backend::Gpu => "gpu",
            Backend::Cpu => "cpu",
            Backend::CpuScalar => "cpu-scalar",
        }
    }
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

impl serde::Serialize for Backend {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for Backend {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Backend, D::Error> {
        use clap::ValueEnum;
        let s = String::deserialize(d)?;
        let all = Backend::value_variants();
        all.iter().copied().find(|b| b.name() == s).ok_or_else(|| {
            let names: Vec<&str> = all.iter().map(|b| b.name()).collect();
            serde::de::Error::custom(format!(
                "backend {s:?}: expected one of {}",
                names.join(", ")
            ))
        })
    }
}

/// Which GPU adapter to open ([`choose_index`](crate::engine::gpu::choose_index) applies it to
/// the adapters found).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AdapterChoice {
    /// An index asked for, as given: where (`--adapter` or `ILCSWEEP_ADAPTER`) and its text,
    /// checked against the adapters once they are listed.
    pub index: Option<(&'static str, String)>,
    /// `WGPU_ADAPTER_NAME`: a substring of the adapter's name (case-insensitive).
    pub name: Option<String>,
    /// Which of several identical best adapters (modulo their number): the first entry of
    /// `CUDA_VISIBLE_DEVICES` if it is a number, else `SLURM_LOCALID`.
    pub local_rank: Option<usize>,
}

/// The settings given as flags (`--backend`, `--chunk-arms`, `--adapter`, `--gpu-memory`), or as
/// a binding's arguments; `None` where not given.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EngineFlags {
    pub backend: Backend,
    pub chunk_arms: Option<u64>,
    pub adapter: Option<usize>,
    /// MiB.
    pub gpu_memory_mib: Option<u64>,
}

/// How to open an engine. `Default` is what a caller gets that gives nothing and reads no
/// environment: `auto`, the adapter's own defaults.
#[derive(Clone, Debug, Default)]
pub struct EngineOptions {
    /// The engine asked for. For the GPU engine, `Auto` also means: run on the CPU engine if the
    /// GPU fails later.
    pub backend: Backend,
    /// Arms per GPU chunk (one storage binding), when forced (`--chunk-arms`).
    pub chunk_arms: Option<u64>,
    /// The GPU adapter.
    pub adapter: AdapterChoice,
    /// Device-memory budget of the GPU engine's buffers, bytes (else the device type's default,
    /// [`default_memory_budget`](crate::engine::gpu::sizing)).
    pub memory_budget: Option<u64>,
    /// The stored command's layout, when forced (`ILCSWEEP_GPU_LAYOUT`; else
    /// [`command_layout`](crate::engine::gpu::command_layout) of the adapter).
    pub layout: Option<CommandLayout>,
    /// Arms per shader invocation, when forced (`ILCSWEEP_GPU_ARMS_PER_INVOCATION`; else
    /// [`default_arms_per_invocation`](crate::engine::gpu::default_arms_per_invocation)).
    pub arms_per_invocation: Option<u32>,
    /// Fault injection (tests; `ILCSWEEP_GPU_FAIL_AFTER`): the GPU engine fails, as a lost
    /// device would, any batch that would take the arms it ran beyond this many.
    #[cfg(feature = "fault-injection")]
    pub fail_after: Option<u64>,
}

/// `name`'s value in `env`, unless unset or blank.
fn given(env: &dyn Fn(&str) -> Option<String>, name: &str) -> Option<String> {
    env(name).filter(|s| !s.trim().is_empty())
}

impl EngineOptions {
    /// The settings: each from its flag, else the `[engine]` key of `config`, else its
    /// environment variable in `env` (`|k| std::env::var(k).ok()` for the process's), else the
    /// engine's default. A bad value is a usage error, one line naming the flag or variable and
    /// the value; an adapter index is checked when the adapters are listed. The variables are
    /// the GPU engine's: a CPU backend (`cpu`, `cpu-scalar`) reads none, so a bad one does not
    /// stop it; bad flags stop every backend.
    pub fn resolve(
        flags: &EngineFlags,
        config: Option<&EngineConfig>,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<EngineOptions, ConfigError> {
        let usage = |m: String| Err(ConfigError::Usage(m));
        let opens_gpu = matches!(flags.backend, Backend::Auto | Backend::Gpu);
        let env = |k: &str| if opens_gpu { env(k) } else { None };
        let env: &dyn Fn(&str) -> Option<String> = &env;
        if flags.chunk_arms == Some(0) {
            return usage("--chunk-arms 0: must be at least 1".into());
        }
        let mib = flags
            .gpu_memory_mib
            .or(config.and_then(|c| c.gpu_memory_mib));
        let memory_budget = match mib {
            Some(0) => return usage("--gpu-memory 0: must be at least 1 MiB".into()),
            Some(m) => Some(m.saturating_mul(1 << 20)),
            None => match env("ILCSWEEP_GPU_MEMORY") {
                Some(v) if !v.trim().is_empty() => match v.trim().parse::<u64>() {
                    Ok(m) if m >= 1 => Some(m << 20),
                    _ => {
                        return usage(format!(
                            "ILCSWEEP_GPU_MEMORY {v}: expected a whole number of MiB, at least 1"
                        ))
                    }
                },
                _ => None,
            },
        };
        let index = match flags.adapter {
            Some(n) => Some(("--adapter", n.to_string())),
            None => given(env, "ILCSWEEP_ADAPTER").map(|v| ("ILCSWEEP_ADAPTER", v)),
        };
        let first_number = |k: &str| {
            given(env, k).and_then(|v| {
                v.split(',')
                    .next()
                    .and_then(|s| s.trim().parse::<usize>().ok())
            })
        };
        let adapter = AdapterChoice {
            index,
            name: given(env, "WGPU_ADAPTER_NAME"),
            local_rank: first_number("CUDA_VISIBLE_DEVICES")
                .or_else(|| first_number("SLURM_LOCALID")),
        };
        let layout = match env("ILCSWEEP_GPU_LAYOUT").as_deref() {
            Some("arm") => Some(CommandLayout::ArmMajor),
            Some("step") => Some(CommandLayout::StepMajor),
            _ => None,
        };
        let arms_per_invocation = match env("ILCSWEEP_GPU_ARMS_PER_INVOCATION").as_deref() {
            Some("2") => Some(2),
            Some("1") => Some(1),
            _ => None,
        };
        Ok(EngineOptions {
            backend: flags.backend,
            chunk_arms: flags.chunk_arms,
            adapter,
            memory_budget,
            layout,
            arms_per_invocation,
            #[cfg(feature = "fault-injection")]
            fail_after: env("ILCSWEEP_GPU_FAIL_AFTER").and_then(|v| v.trim().parse().ok()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resolve(flags: &EngineFlags, mib: Option<u64>, env: &[(&str, &str)]) -> EngineOptions {
        try_resolve(flags, mib, env).unwrap()
    }

    fn try_resolve(
        flags: &EngineFlags,
        mib: Option<u64>,
        env: &[(&str, &str)],
    ) -> Result<EngineOptions, ConfigError> {
        let config = EngineConfig {
            gpu_memory_mib: mib,
        };
        let env = |k: &str| {
            env.iter()
                .find(|(e, _)| *e == k)
                .map(|(_, v)| v.to_string())
        };
        EngineOptions::resolve(flags, Some(&config), &env)
    }

    #[test]
    fn names_are_the_flag_values_and_the_manifest_strings() {
        use crate::engine::EngineKind;
        use clap::ValueEnum;
        for b in Backend::value_variants() {
            assert_eq!(b.to_possible_value().unwrap().get_name(), b.name());
            assert_eq!(serde_json::to_value(b).unwrap(), b.name());
        }
        for k in EngineKind::ALL {
            assert_eq!(k.name().parse::<EngineKind>(), Ok(k));
            assert_eq!(serde_json::to_value(k).unwrap(), k.name());
            assert_eq!(
                serde_json::from_value::<EngineKind>(k.name().into()).unwrap(),
                k
            );
        }
        assert_eq!(
            serde_json::to_value([EngineKind::Cpu, EngineKind::Gpu, EngineKind::GpuThenCpu])
                .unwrap(),
            serde_json::json!(["cpu", "gpu", "gpu+cpu"])
        );
        assert!("GPU".parse::<EngineKind>().is_err());
        assert_eq!(
            EngineKind::of_json(&serde_json::json!("gpu+cpu")),
            Some(EngineKind::GpuThenCpu)
        );
        assert_eq!(EngineKind::of_json(&serde_json::Value::Null), None);
        assert!(EngineKind::GpuThenCpu.is_gpu() && !EngineKind::Cpu.is_gpu());
    }

    #[test]
    fn flags_win_over_config_over_environment() {
        let none = EngineFlags::default();
        let flag = EngineFlags {
            gpu_memory_mib: Some(3),
            adapter: Some(1),
            ..EngineFlags::default()
        };
        let env = [("ILCSWEEP_GPU_MEMORY", "5"), ("ILCSWEEP_ADAPTER", " 2 ")];
        assert_eq!(resolve(&flag, Some(4), &env).memory_budget, Some(3 << 20));
        assert_eq!(resolve(&none, Some(4), &env).memory_budget, Some(4 << 20));
        assert_eq!(resolve(&none, None, &env).memory_budget, Some(5 << 20));
        assert_eq!(resolve(&none, None, &[]).memory_budget, None);
        // A flag or config value hides a bad variable; unset or blank is unset.
        let bad = [("ILCSWEEP_GPU_MEMORY", "lots")];
        assert_eq!(resolve(&flag, None, &bad).memory_budget, Some(3 << 20));
        let blank = [("ILCSWEEP_GPU_MEMORY", " ")];
        assert_eq!(resolve(&none, None, &blank).memory_budget, None);
        let a = resolve(&flag, None, &env).adapter;
        assert_eq!(a.index, Some(("--adapter", "1".to_string())));
        let a = resolve(&none, None, &env).adapter;
        assert_eq!(a.index, Some(("ILCSWEEP_ADAPTER", " 2 ".to_string())));
    }

    #[test]
    fn bad_values_name_the_flag_or_variable() {
        let msg = |f: &EngineFlags, env: &[(&str, &str)]| match try_resolve(f, None, env) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("accepted"),
        };
        let chunk = EngineFlags {
            chunk_arms: Some(0),
            ..EngineFlags::default()
        };
        assert_eq!(msg(&chunk, &[]), "--chunk-arms 0: must be at least 1");
        let mem = EngineFlags {
            gpu_memory_mib: Some(0),
            ..EngineFlags::default()
        };
        assert_eq!(msg(&mem, &[]), "--gpu-memory 0: must be at least 1 MiB");
        for v in ["0", "lots", "-1"] {
            assert_eq!(
                msg(&EngineFlags::default(), &[("ILCSWEEP_GPU_MEMORY", v)]),
                format!("ILCSWEEP_GPU_MEMORY {v}: expected a whole number of MiB, at least 1")
            );
        }
    }

    #[test]
    fn adapter_hints_layout_and_arms_per_invocation() {
        let none = EngineFlags::default();
        let o = resolve(
            &none,
            None,
            &[
                ("WGPU_ADAPTER_NAME", "H100"),
                ("CUDA_VISIBLE_DEVICES", "GPU-1f2e"),
                ("SLURM_LOCALID", "3"),
                ("ILCSWEEP_GPU_LAYOUT", "arm"),
                ("ILCSWEEP_GPU_ARMS_PER_INVOCATION", "2"),
            ],
        );
        assert_eq!(o.adapter.name.as_deref(), Some("H100"));
        assert_eq!(o.adapter.local_rank, Some(3));
        assert_eq!(o.layout, Some(CommandLayout::ArmMajor));
        assert_eq!(o.arms_per_invocation, Some(2));
        let o = resolve(
            &none,
            None,
            &[
                ("CUDA_VISIBLE_DEVICES", "4,5"),
                ("SLURM_LOCALID", "3"),
                ("ILCSWEEP_GPU_LAYOUT", "Arm"),
                ("ILCSWEEP_GPU_ARMS_PER_INVOCATION", "3"),
            ],
        );
        assert_eq!(o.adapter.local_rank, Some(4));
        assert_eq!((o.layout, o.arms_per_invocation), (None, None));
        let d = resolve(&none, None, &[]);
        assert_eq!(d.adapter, AdapterChoice::default());
    }

    #[test]
    fn a_cpu_backend_reads_no_variable() {
        let env = [
            ("ILCSWEEP_GPU_MEMORY", "lots"),
            ("ILCSWEEP_ADAPTER", "7"),
            ("ILCSWEEP_GPU_LAYOUT", "arm"),
        ];
        for backend in [Backend::Cpu, Backend::CpuScalar] {
            let flags = EngineFlags {
                backend,
                ..EngineFlags::default()
            };
            let o = resolve(&flags, None, &env);
            assert_eq!((o.memory_budget, o.layout), (None, None));
            assert_eq!(o.adapter, AdapterChoice::default());
            // Flags are checked whatever the backend.
            let bad = EngineFlags {
                gpu_memory_mib: Some(0),
                ..flags
            };
            assert!(try_resolve(&bad, None, &env).is_err());
        }
        for backend in [Backend::Auto, Backend::Gpu] {
            let flags = EngineFlags {
                backend,
                ..EngineFlags::default()
            };
            assert!(try_resolve(&flags, None, &env).is_err());
        }
    }
}

//! Validation of a configuration, key by key: every error names the key and the bad value.

use crate::physics::model::{min_det_mass, ArmParams};
use crate::setup::config::{Config, ConfigError, LawConfig, Mismatch};

pub fn pos(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(key, v, "must be a finite number > 0"))
    }
}

pub fn nonneg(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(key, v, "must be a finite number ≥ 0"))
    }
}

pub fn finite(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::invalid(key, v, "must be finite"))
    }
}

pub fn fmt2(v: [f64; 2]) -> String {
    format!("[{}, {}]", v[0], v[1])
}

/// Checks that an arm is physical: positive masses, lengths, inertias; 0 < lc ≤ l; M(q) SPD.
pub fn validate_arm(prefix: &str, p: &ArmParams<f64>) -> Result<(), ConfigError> {
    for (k, v) in [
        ("m1", p.m1),
        ("m2", p.m2),
        ("l1", p.l1),
        ("l2", p.l2),
        ("lc1", p.lc1),
        ("lc2", p.lc2),
        ("i1", p.i1),
        ("i2", p.i2),
    ] {
        pos(&format!("{prefix}.{k}"), v)?;
    }
    nonneg(&format!("{prefix}.g"), p.g)?;
    if p.lc1 > p.l1 {
        return Err(ConfigError::invalid(
            &format!("{prefix}.lc1"),
            p.lc1,
            format!(
                "the centre of mass lies beyond the link (lc1 > l1 = {})",
                p.l1
            ),
        ));
    }
    if p.lc2 > p.l2 {
        return Err(ConfigError::invalid(
            &format!("{prefix}.lc2"),
            p.lc2,
            format!(
                "the centre of mass lies beyond the link (lc2 > l2 = {})",
                p.l2
            ),
        ));
    }
    let (m11, det) = min_det_mass(p);
    if m11 <= 0.0 || det <= 0.0 {
        return Err(ConfigError::invalid(
            prefix,
            format!("min det M = {det:.4}"),
            "M(q) is not positive definite for every q2",
        ));
    }
    Ok(())
}

/// The number of control steps `S = T/dt`, which must be a whole number.
pub fn step_count(t_end: f64, dt: f64) -> Result<u32, ConfigError> {
    let s = (t_end / dt).round();
    if (s * dt - t_end).abs() > 1e-9 * t_end {
        return Err(ConfigError::invalid(
            "sim.dt",
            dt,
            format!("sim.t_end = {t_end} must be a whole number of control periods"),
        ));
    }
    if !(1.0..=1e8).contains(&s) {
        return Err(ConfigError::invalid(
            "sim.dt",
            dt,
            format!("gives {s} control steps (1 to 1e8 allowed)"),
        ));
    }
    Ok(s as u32)
}

/// The trajectory, the plant's mismatch, noise and disturbance, and the controller's `ua_hat`.
pub fn validate_inputs(c: &Config) -> Result<(), ConfigError> {
    let t = &c.trajectory;
    for (k, v) in [
        ("amplitude", t.amplitude),
        ("omega", t.omega),
        ("phase", t.phase),
        ("offset", t.offset),
    ] {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(ConfigError::invalid(
                &format!("trajectory.{k}"),
                fmt2(v),
                "must be finite",
            ));
        }
    }
    let pl = &c.plant;
    let scalar = pl.mismatch.scalar();
    for (k, p) in Mismatch::KEYS.iter().zip(pl.mismatch.values()) {
        if !(p.is_finite() && (0.0..1.0).contains(&p)) {
            let key = match scalar {
                Some(_) => "plant.mismatch".to_string(),
                None => format!("plant.mismatch.{k}"),
            };
            return Err(ConfigError::invalid(&key, p, "must be in [0, 1)"));
        }
    }
    nonneg("plant.noise_q", pl.noise_q)?;
    nonneg("plant.noise_qd", pl.noise_qd)?;
    let d = &pl.disturbance;
    for (k, v) in [("constant", d.constant), ("amplitude", d.amplitude)] {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(ConfigError::invalid(
                &format!("plant.disturbance.{k}"),
                fmt2(v),
                "must be finite",
            ));
        }
    }
    finite("plant.disturbance.omega", d.omega)?;
    finite("plant.disturbance.phase", d.phase)?;
    if !d.amplitude_sd.iter().all(|x| x.is_finite() && *x >= 0.0) {
        return Err(ConfigError::invalid(
            "plant.disturbance.amplitude_sd",
            fmt2(d.amplitude_sd),
            "must be finite and ≥ 0 (N·m)",
        ));
    }
    nonneg("plant.disturbance.phase_sd", d.phase_sd)?;
    if !(d.rho.is_finite() && (0.0..1.0).contains(&d.rho)) {
        return Err(ConfigError::invalid(
            "plant.disturbance.rho",
            d.rho,
            "must be in [0, 1)",
        ));
    }
    let ua = c.controller.ua_hat;
    if !ua.iter().all(|x| x.is_finite()) {
        return Err(ConfigError::invalid(
            "controller.ua_hat",
            fmt2(ua),
            "must be finite",
        ));
    }
    Ok(())
}

/// The learning law's gains and window factor.
pub fn validate_law(l: &LawConfig) -> Result<(), ConfigError> {
    for (k, v) in [("law.gamma_p", l.gamma_p), ("law.gamma_d", l.gamma_d)] {
        if !v.iter().all(|x| x.is_finite() && *x >= 0.0) {
            return Err(ConfigError::invalid(
                k,
                fmt2(v),
                "gains must be finite and ≥ 0",
            ));
        }
    }
    if !(l.a.is_finite() && l.a >= 1.0) {
        return Err(ConfigError::invalid(
            "law.a",
            l.a,
            "must be ≥ 1 (eq. 14 asks a > 1; 1 is the fixed window)",
        ));
    }
    Ok(())
}

/// The horizon, control period, substeps, trials, arms, divergence bound and window `h`; returns
/// the number of control steps.
pub fn validate_sim(c: &Config) -> Result<u32, ConfigError> {
    let l = &c.law;
    let s = &c.sim;
    pos("sim.t_end", s.t_end)?;
    pos("sim.dt", s.dt)?;
    let steps = step_count(s.t_end, s.dt)?;
    if !(s.substeps >= 1 && s.substeps <= 1000) {
        return Err(ConfigError::invalid(
            "sim.substeps",
            s.substeps,
            "must be 1 to 1000",
        ));
    }
    if !(s.trials >= 1 && s.trials <= 10_000) {
        return Err(ConfigError::invalid(
            "sim.trials",
            s.trials,
            "must be 1 to 10000",
        ));
    }
    if !(s.arms >= 1 && s.arms <= u32::MAX as u64) {
        return Err(ConfigError::invalid(
            "sim.arms",
            s.arms,
            "must be 1 to 4294967295",
        ));
    }
    pos("sim.divergence_bound", s.divergence_bound)?;
    if !(l.h.is_finite() && l.h > 0.0 && l.h < s.t_end) {
        return Err(ConfigError::invalid(
            "law.h",
            l.h,
            format!("must be in (0, T = {})", s.t_end),
        ));
    }
    Ok(steps)
}

/// The initial-state spreads and the metrics' tolerances.
pub fn validate_init_metrics(c: &Config) -> Result<(), ConfigError> {
    if c.engine.gpu_memory_mib == Some(0) {
        return Err(ConfigError::invalid(
            "engine.gpu_memory_mib",
            0,
            "must be at least 1 (MiB), or left out for the device's default",
        ));
    }
    for (k, v) in [
        ("init.half_width", c.init.half_width),
        ("init.sigma", c.init.sigma),
    ] {
        if !v.iter().all(|x| x.is_finite() && *x >= 0.0) {
            return Err(ConfigError::invalid(
                k,
                format!("{v:?}"),
                "must be finite and ≥ 0",
            ));
        }
    }
    let m = &c.metrics;
    pos("metrics.tol", m.tol)?;
    pos("metrics.epsilon", m.epsilon)?;
    if !(m.tail.is_finite() && m.tail > 0.0 && m.tail <= 1.0) {
        return Err(ConfigError::invalid(
            "metrics.tail",
            m.tail,
            "must be in (0, 1]",
        ));
    }
    Ok(())
}

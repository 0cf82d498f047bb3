//! The float type the physics is written over: `f64` for the CPU reference, `f32` to
//! separate rounding from bugs (and to mirror the WGSL, which has no `f64`).

use nalgebra::RealField;

/// A real scalar the model, the controller and the learning law are generic over.
pub trait Real: RealField + Copy + Send + Sync + 'static {
    /// The constant `x`, converted from `f64`.
    fn lit(x: f64) -> Self;
    /// Back to `f64` (exact for `f32` and `f64`).
    fn to_f64(self) -> f64;
}

impl Real for f64 {
    #[inline(always)]
    fn lit(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
}

impl Real for f32 {
    #[inline(always)]
    fn lit(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
}

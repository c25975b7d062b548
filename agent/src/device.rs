//! The one place that chooses the burn backend and device of the agent's networks.
//!
//! Every network of this crate is created on a [`Backend`]'s [`Backend::device`] (inference) or
//! [`Backend::autodiff_device`] (training). The default is burn's pure-Rust `flex` CPU backend;
//! `ndarray` (feature `ndarray`) is kept for comparison only, and `cuda` (feature `cuda`) for a
//! GPU learner.
//!
//! Threads: with burn's default features off, as in this workspace, flex runs every operation on
//! the calling thread (its `rayon` feature is not enabled; it made these small matrices slower,
//! see `../shared/reference/dependencies.md`), so one learner uses one core and actors may run
//! one per core without oversubscription.
//!
//! Denormals: call [`flush_denormals`] on every thread that trains or runs networks. Adam's
//! moment estimates of parameters whose gradient is zero (dead ReLU units, sparse rewards) decay
//! geometrically into the subnormal range, where each x86 multiply or divide takes a microcode
//! assist; measured here, TD3 on a fixed sparse-reward batch fell from ~195 to ~70 updates/s after
//! 2,000 updates without flushing and stayed at ~190 with it (`csr bench learner --sustained`).
//! The `csr` binary turns it on for its main thread, where every subcommand runs its networks.

#[cfg(target_arch = "x86_64")]
use std::arch::asm;
use std::fmt;
use std::str::FromStr;

use burn::tensor::Device;

/// Turns flush-to-zero and denormals-are-zero (MXCSR bits 15 and 6) on or off for the calling
/// thread's SSE and AVX arithmetic (threads it spawns later inherit the setting). On, subnormal
/// floats become 0 instead of taking a slow path (see the module docs); results differ only for
/// values below 1.2e-38. Returns whether this target supports it (x86_64); elsewhere it does
/// nothing.
pub fn flush_denormals(on: bool) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        const FLUSH_TO_ZERO: u32 = 1 << 15;
        const DENORMALS_ARE_ZERO: u32 = 1 << 6;
        let mut csr: u32 = 0;
        // SAFETY: stmxcsr/ldmxcsr read and write the 4-byte MXCSR through a valid pointer; only
        // the two rounding-mode-neutral flush bits change.
        unsafe {
            asm!("stmxcsr [{}]", in(reg) &raw mut csr, options(nostack, preserves_flags));
            let bits = FLUSH_TO_ZERO | DENORMALS_ARE_ZERO;
            csr = if on { csr | bits } else { csr & !bits };
            asm!("ldmxcsr [{}]", in(reg) &raw const csr, options(nostack, preserves_flags, readonly));
        }
        true
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = on;
        false
    }
}

/// A burn backend that this build can run the agent's networks on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// burn's pure-Rust CPU backend (the default).
    #[default]
    Flex,
    /// burn's deprecated NdArray CPU backend, for the comparison of `csr bench learner`.
    #[cfg(feature = "ndarray")]
    NdArray,
    /// burn's CUDA backend, first GPU.
    #[cfg(feature = "cuda")]
    Cuda,
}

impl Backend {
    /// All backends compiled into this build, default first.
    pub const ALL: &'static [Backend] = &[
        Backend::Flex,
        #[cfg(feature = "ndarray")]
        Backend::NdArray,
        #[cfg(feature = "cuda")]
        Backend::Cuda,
    ];

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Flex => "flex",
            #[cfg(feature = "ndarray")]
            Backend::NdArray => "ndarray",
            #[cfg(feature = "cuda")]
            Backend::Cuda => "cuda",
        }
    }

    /// The plain device (no gradient tracking): inference, target networks.
    pub fn device(self) -> Device {
        match self {
            Backend::Flex => Device::flex(),
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)] // kept on purpose, for the flex-vs-ndarray comparison
            Backend::NdArray => Device::ndarray(),
            #[cfg(feature = "cuda")]
            Backend::Cuda => Device::cuda(0),
        }
    }

    /// The same device with autodiff: the networks that are trained live here.
    pub fn autodiff_device(self) -> Device {
        self.device().autodiff()
    }
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Backend {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Backend::ALL
            .iter()
            .copied()
            .find(|b| b.name() == s)
            .ok_or_else(|| {
                let names: Vec<_> = Backend::ALL.iter().map(|b| b.name()).collect();
                format!(
                    "unknown backend {s:?} (this build has: {}; `ndarray` and `cuda` are cargo \
                     features of csr-agent)",
                    names.join(", ")
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::hint::black_box;

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn flushing_turns_subnormal_results_into_zero_and_back() {
        std::thread::spawn(|| {
            let halve_smallest_normal = || black_box(f32::MIN_POSITIVE) * black_box(0.5);
            assert!(flush_denormals(true));
            assert_eq!(halve_smallest_normal(), 0.0);
            assert!(flush_denormals(false));
            assert!(halve_smallest_normal().is_subnormal());
        })
        .join()
        .unwrap();
    }
}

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

use std::fmt;
use std::str::FromStr;

use burn::tensor::Device;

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

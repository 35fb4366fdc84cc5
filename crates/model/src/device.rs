//! Choice of the compute device. Flex (pure-Rust CPU) is the default; `wgpu` and `ndarray`
//! are cargo features of this crate.

use burn::prelude::Device;

/// A compute backend that this build can run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// Pure-Rust CPU backend with SIMD and rayon threads (default).
    #[cfg(feature = "flex")]
    Flex,
    /// wgpu on the best adapter the machine offers (a GPU, or Mesa lavapipe on CPU).
    #[cfg(feature = "wgpu")]
    Wgpu,
    /// wgpu pinned to a CPU adapter (Mesa lavapipe); what CI exercises.
    #[cfg(feature = "wgpu")]
    WgpuCpu,
    /// The deprecated NdArray CPU backend.
    #[cfg(feature = "ndarray")]
    NdArray,
}

/// The backend named `name` is not compiled into this build.
#[derive(Debug, thiserror::Error)]
#[error("unknown or disabled backend {name:?}; this build supports: {available}")]
pub struct UnknownBackend {
    /// The requested name.
    pub name: String,
    /// Names this build accepts, comma separated.
    pub available: String,
}

impl Backend {
    /// Every backend compiled into this build, with its name.
    pub fn available() -> Vec<(&'static str, Backend)> {
        vec![
            #[cfg(feature = "flex")]
            ("flex", Backend::Flex),
            #[cfg(feature = "wgpu")]
            ("wgpu", Backend::Wgpu),
            #[cfg(feature = "wgpu")]
            ("wgpu-cpu", Backend::WgpuCpu),
            #[cfg(feature = "ndarray")]
            ("ndarray", Backend::NdArray),
        ]
    }

    /// The backend called `name` (`flex`, `wgpu`, `wgpu-cpu`, `ndarray`).
    pub fn from_name(name: &str) -> Result<Self, UnknownBackend> {
        let available = Self::available();
        available
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, b)| *b)
            .ok_or_else(|| UnknownBackend {
                name: name.to_string(),
                available: available
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// The default backend: `$S2A_BACKEND` when set, else the first compiled of flex, wgpu, ndarray.
    pub fn from_env() -> Result<Self, UnknownBackend> {
        match std::env::var("S2A_BACKEND") {
            Ok(name) if !name.is_empty() => Self::from_name(&name),
            _ => Ok(Self::available()
                .first()
                .expect("model crate built without any backend feature")
                .1),
        }
    }

    /// A device of this backend.
    pub fn device(self) -> Device {
        match self {
            #[cfg(feature = "flex")]
            Backend::Flex => Device::flex(),
            #[cfg(feature = "wgpu")]
            Backend::Wgpu => Device::wgpu(burn::prelude::DeviceKind::DefaultDevice),
            #[cfg(feature = "wgpu")]
            Backend::WgpuCpu => Device::wgpu(burn::prelude::DeviceKind::Cpu),
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)]
            Backend::NdArray => Device::ndarray(),
        }
    }
}

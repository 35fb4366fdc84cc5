//! Choice of the compute device. Flex (pure-Rust CPU) is the default; `wgpu`, `cuda` and
//! `ndarray` are cargo features of this crate.

use std::str::FromStr;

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
    /// NVIDIA GPUs through CubeCL's CUDA runtime (driver and NVRTC loaded at run time).
    #[cfg(feature = "cuda")]
    Cuda,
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
            #[cfg(feature = "cuda")]
            ("cuda", Backend::Cuda),
        ]
    }

    /// The backend called `name` (`flex`, `wgpu`, `wgpu-cpu`, `ndarray`, `cuda`).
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

    /// The default device of this backend.
    pub fn device(self) -> Device {
        DeviceSpec {
            backend: self,
            index: None,
        }
        .device()
    }

    /// Whether the backend addresses several devices by index (GPUs), not the one CPU.
    fn indexed(self) -> bool {
        match self {
            #[cfg(feature = "wgpu")]
            Backend::Wgpu => true,
            #[cfg(feature = "cuda")]
            Backend::Cuda => true,
            _ => false,
        }
    }
}

/// A device named on the command line: a backend name (see [`Backend::from_name`]) with an
/// optional `:index` for GPUs: `cuda:1`, or `wgpu:0` for the first discrete GPU. CPU backends
/// take no index: `flex,flex` names the one CPU twice (two shards computed at once, each on
/// its share of the cores, which is what the data-parallel equivalence test runs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DeviceSpec {
    /// The backend.
    pub backend: Backend,
    /// Which of the backend's devices; `None` for its default one.
    pub index: Option<usize>,
}

/// A `--devices` entry that names no device of this build.
#[derive(Debug, thiserror::Error)]
pub enum DeviceSpecError {
    /// The backend part is unknown or not compiled in.
    #[error(transparent)]
    Backend(#[from] UnknownBackend),
    /// The index is not a number, or the backend takes none.
    #[error("device {spec:?}: {why}")]
    Index {
        /// The entry as given.
        spec: String,
        /// What was expected.
        why: &'static str,
    },
}

impl FromStr for DeviceSpec {
    type Err = DeviceSpecError;

    fn from_str(spec: &str) -> Result<Self, Self::Err> {
        let (name, index) = match spec.split_once(':') {
            Some((name, index)) => (name, Some(index)),
            None => (spec, None),
        };
        let backend = Backend::from_name(name.trim())?;
        let bad = |why| DeviceSpecError::Index {
            spec: spec.to_string(),
            why,
        };
        let index = match index {
            None => None,
            Some(_) if !backend.indexed() => {
                return Err(bad("a CPU backend has one device and takes no index"));
            }
            Some(i) => Some(
                i.trim()
                    .parse::<usize>()
                    .map_err(|_| bad("expected a device index such as cuda:0"))?,
            ),
        };
        Ok(Self { backend, index })
    }
}

impl DeviceSpec {
    /// The device (plain; call `.autodiff()` for training).
    pub fn device(self) -> Device {
        #[cfg_attr(not(any(feature = "wgpu", feature = "cuda")), allow(unused_variables))]
        let index = self.index;
        match self.backend {
            #[cfg(feature = "flex")]
            Backend::Flex => Device::flex(),
            #[cfg(feature = "wgpu")]
            Backend::Wgpu => Device::wgpu(match index {
                Some(i) => burn::prelude::DeviceKind::DiscreteGpu(i),
                None => burn::prelude::DeviceKind::DefaultDevice,
            }),
            #[cfg(feature = "wgpu")]
            Backend::WgpuCpu => Device::wgpu(burn::prelude::DeviceKind::Cpu),
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)]
            Backend::NdArray => Device::ndarray(),
            #[cfg(feature = "cuda")]
            Backend::Cuda => Device::cuda(index.unwrap_or(0)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_specs_parse_and_name_what_is_wrong() {
        let flex: DeviceSpec = "flex".parse().unwrap();
        assert_eq!((flex.backend, flex.index), (Backend::Flex, None));
        let err = "flex:1".parse::<DeviceSpec>().unwrap_err().to_string();
        assert!(
            err.contains("\"flex:1\"") && err.contains("takes no index"),
            "{err}"
        );
        let err = "tpu:0".parse::<DeviceSpec>().unwrap_err().to_string();
        assert!(err.contains("\"tpu\"") && err.contains("flex"), "{err}");
        #[cfg(feature = "wgpu")]
        {
            let gpu: DeviceSpec = "wgpu:1".parse().unwrap();
            assert_eq!((gpu.backend, gpu.index), (Backend::Wgpu, Some(1)));
            let err = "wgpu:x".parse::<DeviceSpec>().unwrap_err().to_string();
            assert!(err.contains("expected a device index"), "{err}");
        }
    }
}

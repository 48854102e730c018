//! Backends chosen at compile time by cargo features, picked at run time by name.

use core::fmt;
use core::str::FromStr;

use burn::tensor::Device;

use crate::ConfigError;

/// A compute backend of burn-comm: Flex (default CPU), NdArray (CPU, deprecated upstream),
/// or wgpu (GPU, or software Vulkan without one).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BackendKind {
    /// Burn's Flex CPU backend (feature `flex`, default).
    Flex,
    /// Burn's NdArray CPU backend (feature `ndarray`).
    NdArray,
    /// Burn's wgpu backend through CubeCL (feature `wgpu`).
    Wgpu,
}

impl BackendKind {
    /// Every backend, compiled in or not.
    pub const ALL: [BackendKind; 3] = [BackendKind::Flex, BackendKind::NdArray, BackendKind::Wgpu];

    /// The name used on the command line and as the cargo feature.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Flex => "flex",
            BackendKind::NdArray => "ndarray",
            BackendKind::Wgpu => "wgpu",
        }
    }

    /// Whether this build has the backend.
    pub fn is_compiled(self) -> bool {
        match self {
            BackendKind::Flex => cfg!(feature = "flex"),
            BackendKind::NdArray => cfg!(feature = "ndarray"),
            BackendKind::Wgpu => cfg!(feature = "wgpu"),
        }
    }

    /// The backends compiled into this build.
    pub fn compiled() -> Vec<BackendKind> {
        Self::ALL.into_iter().filter(|b| b.is_compiled()).collect()
    }

    /// The backend's device (without autodiff; add it with `.autodiff()`).
    pub fn device(self) -> Result<Device, ConfigError> {
        match self {
            #[cfg(feature = "flex")]
            BackendKind::Flex => Ok(Device::flex()),
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)]
            // NdArray is deprecated in Burn 0.22 but supported here.
            BackendKind::NdArray => Ok(Device::ndarray()),
            #[cfg(feature = "wgpu")]
            BackendKind::Wgpu => Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice)),
            #[allow(unreachable_patterns)]
            other => Err(ConfigError::BackendNotCompiled(other.name().to_string())),
        }
    }
}

/// Serializes seeded work on Burn's CPU RNGs, which are process-global (one generator per
/// backend, shared by every thread): code that seeds a device and needs a reproducible stream —
/// a training run, a seeded test — holds this guard, so other threads of the process that do the
/// same take turns instead of interleaving their draws. A panicked holder does not poison it.
pub fn rng_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The default CPU device: Flex where compiled in, else NdArray.
///
/// # Panics
/// If neither CPU backend is compiled in.
pub fn default_cpu_device() -> Device {
    [BackendKind::Flex, BackendKind::NdArray]
        .into_iter()
        .find_map(|b| b.device().ok())
        .expect("burn-comm needs the `flex` or `ndarray` feature for a CPU device")
}

/// Whether `device` is one of the CPU backends (Flex, NdArray), autodiff or not.
pub fn is_cpu(device: &Device) -> bool {
    [BackendKind::Flex, BackendKind::NdArray]
        .into_iter()
        .filter_map(|b| b.device().ok())
        .any(|cpu| cpu == *device)
}

impl fmt::Display for BackendKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for BackendKind {
    type Err = ConfigError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let norm = s.trim().to_ascii_lowercase();
        Self::ALL
            .into_iter()
            .find(|b| b.name() == norm)
            .ok_or_else(|| ConfigError::UnknownBackend(s.to_string()))
    }
}

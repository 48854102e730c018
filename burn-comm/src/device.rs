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

/// The SIMD instruction level that Flex's vector kernels dispatch on at run time on this CPU:
/// `x86-64-v4` (AVX-512), `x86-64-v3` (AVX2 + FMA), `x86-64-v2`, `x86-64` (scalar), or the
/// target architecture's name elsewhere (`aarch64`, …).
///
/// Flex (through `macerator`) picks its reduction kernels by this level, and a wider vector
/// sums in another order: the same binary and seed give results that differ in the last bits
/// (then grow through training) across levels. Bit-equal results need the same level *and* the
/// same cache geometry ([`cpu_caches`]): runs record both in `summary.json` so that an exact
/// comparison is made only where it can hold.
/// The feature lists mirror macerator 0.5's `V4`, `V3` and `V2`; matrix products (`gemm`,
/// built without its `x86-v4` feature) use AVX2 on both of the first two levels.
pub fn cpu_simd_level() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        macro_rules! all_detected {
            ($($feature:tt),*) => { true $(&& std::is_x86_feature_detected!($feature))* };
        }
        let v2 = all_detected!("sse3", "ssse3", "sse4.1", "sse4.2", "popcnt");
        let v3 = v2 && all_detected!("avx", "avx2", "bmi1", "bmi2", "fma", "lzcnt", "f16c");
        let v4 = v3 && all_detected!("avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl");
        match (v4, v3, v2) {
            (true, _, _) => "x86-64-v4",
            (_, true, _) => "x86-64-v3",
            (_, _, true) => "x86-64-v2",
            _ => "x86-64",
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        std::env::consts::ARCH
    }
}

/// The CPU's data caches as Flex's matrix products read them (`gemm`'s `CACHE_INFO`, from
/// `cpuid`): `L1d 48 KiB 12-way 64 B, L2 1280 KiB 20-way 64 B, L3 49152 KiB 12-way 64 B`.
/// `None` without the `flex` feature.
///
/// `gemm` blocks a product's inner dimension by the L1 cache's size and associativity (its
/// `kc`, for f32 on AVX2: 1024 with a 48 KiB 12-way L1d, 512 with a 32 KiB 8-way one), so a
/// long inner dimension (a weight gradient's, summed over a batch's rows: 800 for E = 32 over
/// 25 steps) is summed in chunks whose boundaries depend on the cache: two CPUs of one
/// [`cpu_simd_level`] can give results that differ in the last bits. Runs record both, and an
/// exact comparison is made only where both agree.
pub fn cpu_caches() -> Option<String> {
    #[cfg(feature = "flex")]
    {
        let caches = *gemm_common::cache::CACHE_INFO;
        let level = |name: &str, cache: &gemm_common::cache::CacheInfo| {
            format!(
                "{name} {} KiB {}-way {} B",
                cache.cache_bytes / 1024,
                cache.associativity,
                cache.cache_line_bytes
            )
        };
        Some(format!(
            "{}, {}, {}",
            level("L1d", &caches[0]),
            level("L2", &caches[1]),
            level("L3", &caches[2])
        ))
    }
    #[cfg(not(feature = "flex"))]
    {
        None
    }
}

/// The machine a run trains on, as `summary.json` records it: the CPU's model name (Linux's
/// `/proc/cpuinfo`; `unknown CPU` elsewhere), the logical CPUs this process may use, and the
/// operating system and architecture: `AMD EPYC, 2 CPUs, linux x86_64`. With
/// [`cpu_simd_level`] and [`cpu_caches`] it says which machines can give a run's bits again.
pub fn machine() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find_map(|l| l.strip_prefix("model name")?.split_once(':'))
                .map(|(_, name)| name.split_whitespace().collect::<Vec<_>>().join(" "))
        })
        .filter(|name| !name.is_empty())
        .unwrap_or_else(|| "unknown CPU".to_string());
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!(
        "{model}, {cpus} CPU{}, {} {}",
        if cpus == 1 { "" } else { "s" },
        std::env::consts::OS,
        std::env::consts::ARCH
    )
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cpu_simd_level_is_an_x86_64_level_or_the_architecture() {
        let level = cpu_simd_level();
        #[cfg(target_arch = "x86_64")]
        {
            assert!(
                ["x86-64-v4", "x86-64-v3", "x86-64-v2", "x86-64"].contains(&level),
                "{level}"
            );
            let avx512 = std::is_x86_feature_detected!("avx512f")
                && std::is_x86_feature_detected!("avx512bw")
                && std::is_x86_feature_detected!("avx512cd")
                && std::is_x86_feature_detected!("avx512dq")
                && std::is_x86_feature_detected!("avx512vl");
            let avx2 =
                std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
            match level {
                "x86-64-v4" => assert!(avx512 && avx2),
                "x86-64-v3" => assert!(avx2 && !avx512),
                _ => assert!(!avx2),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        assert_eq!(level, std::env::consts::ARCH);
        assert_eq!(level, cpu_simd_level(), "stable within a process");
    }

    #[test]
    fn the_machine_names_a_cpu_a_count_of_cpus_and_the_system() {
        let machine = machine();
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        assert!(machine.contains(&format!(", {cpus} CPU")), "{machine}");
        assert!(
            machine.ends_with(&format!(
                " {} {}",
                std::env::consts::OS,
                std::env::consts::ARCH
            )),
            "{machine}"
        );
        assert!(!machine.contains('+'), "`+` joins machines in summary.json");
        assert_eq!(machine, super::machine(), "stable within a process");
    }

    #[test]
    #[cfg(feature = "flex")]
    fn the_cpu_caches_name_three_levels_an_l1d_no_larger_than_the_l2_and_are_stable() {
        let caches = cpu_caches().unwrap();
        let kib: Vec<usize> = caches
            .split(", ")
            .map(|level| level.split(' ').nth(1).unwrap().parse().unwrap())
            .collect();
        assert_eq!(kib.len(), 3, "{caches}");
        assert!(
            caches.starts_with("L1d ") && caches.contains(", L2 "),
            "{caches}"
        );
        assert!(kib[0] >= 1 && kib[0] <= kib[1], "{caches}");
        assert!(
            !caches.contains('+'),
            "{caches}: `+` joins two machines' in summary.json"
        );
        assert_eq!(Some(caches), cpu_caches(), "stable within a process");
    }
}

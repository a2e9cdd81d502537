//! Which kernels the matrix products run on, and on what CPU: MKL's choice made by the
//! CPU's features on every vendor, and a record of it for logs and reports.
//!
//! The MKL linked into `libtorch_cpu.so` asks `mkl_serv_intel_cpu_true` whether the CPU is
//! Intel's before it looks at the CPU's features; on any other vendor it takes a generic
//! path (the learner's step ~1.7x slower on AMD Zen 5, `docs/runtime.md#libtorch`). This
//! crate defines that function as "yes", and every binary that links libtorch exports it
//! (`build/libtorch_rpath.rs`), so the dynamic linker binds libtorch's calls to this one and
//! MKL chooses by features alone, on Intel as before. [`KernelPath::detect`] checks that
//! the binding took and names the kernels MKL then runs.

use std::ffi::{c_int, c_void};
use std::sync::OnceLock;

/// The environment variable that gives MKL its own vendor check back (`vendor`), to compare
/// with or to rerun a run made that way; unset or anything else: kernels by features.
pub const DISPATCH_VAR: &str = "EBE_MKL_DISPATCH";

/// Answers MKL's vendor check with "Intel": kernels by CPU features (AVX2, AVX-512) on
/// any x86 CPU; with `EBE_MKL_DISPATCH=vendor`, MKL's own answer. Exported from the
/// binaries by their link flags; see the module doc. MKL asks before its first product.
#[no_mangle]
pub extern "C" fn mkl_serv_intel_cpu_true() -> c_int {
    static ANSWER: OnceLock<c_int> = OnceLock::new();
    *ANSWER.get_or_init(|| {
        if std::env::var_os(DISPATCH_VAR).is_some_and(|v| v == "vendor") {
            mkl_own_vendor_check()
        } else {
            1
        }
    })
}

/// MKL's own vendor check: the next definition after this binary's, libtorch_cpu.so's.
fn mkl_own_vendor_check() -> c_int {
    // SAFETY: dlsym with a NUL-terminated name only looks the symbol up.
    let next = unsafe { libc::dlsym(libc::RTLD_NEXT, c"mkl_serv_intel_cpu_true".as_ptr()) };
    if next.is_null() {
        return 0;
    }
    // SAFETY: the symbol is MKL's `int mkl_serv_intel_cpu_true(void)`.
    let check: extern "C" fn() -> c_int = unsafe { std::mem::transmute(next) };
    check()
}

extern "C" {
    /// The code branch MKL's automatic dispatch runs (its `MKL_CBWR_*` numbering).
    fn mkl_serv_cbwr_get_auto_branch() -> c_int;
}

/// Where the learner's products run: the CPU and MKL's kernels, for the log, `learner info`
/// and every run's report.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KernelPath {
    /// `/proc/cpuinfo`'s `model name`, e.g. "AMD EPYC 9R45".
    pub cpu_model: String,
    /// `vendor_id`: GenuineIntel, AuthenticAMD, ...
    pub cpu_vendor: String,
    /// The kernels MKL dispatches to, e.g. "AVX-512", "AVX2", "generic".
    pub mkl_kernels: String,
    /// Whether MKL's vendor check is answered "Intel" by this binary (kernels by features).
    pub dispatch_by_features: bool,
    /// Intra-op threads libtorch runs on.
    pub threads: i32,
    /// Vector extensions this build was compiled for (`.cargo/config.toml`).
    pub build_features: String,
}

impl KernelPath {
    /// Reads the CPU, asks MKL which branch it runs and whether our vendor answer is the
    /// one the dynamic linker binds.
    pub fn detect() -> KernelPath {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let field = |key: &str| {
            cpuinfo
                .lines()
                .find(|l| l.split(':').next().is_some_and(|k| k.trim() == key))
                .and_then(|l| l.split_once(':'))
                .map_or_else(|| "unknown".to_string(), |(_, v)| v.trim().to_string())
        };
        // SAFETY: dlsym with a NUL-terminated name only looks the symbol up.
        let bound = unsafe { libc::dlsym(libc::RTLD_DEFAULT, c"mkl_serv_intel_cpu_true".as_ptr()) };
        let ours = mkl_serv_intel_cpu_true as extern "C" fn() -> c_int as *mut c_void;
        // SAFETY: an MKL service function without arguments; it only reads the CPU's id.
        let branch = unsafe { mkl_serv_cbwr_get_auto_branch() };
        let features = [
            ("avx2", cfg!(target_feature = "avx2")),
            ("fma", cfg!(target_feature = "fma")),
            ("avx512f", cfg!(target_feature = "avx512f")),
        ];
        KernelPath {
            cpu_model: field("model name"),
            cpu_vendor: field("vendor_id"),
            mkl_kernels: branch_name(branch),
            dispatch_by_features: bound == ours && mkl_serv_intel_cpu_true() == 1,
            threads: tch::get_num_threads(),
            build_features: features
                .iter()
                .filter(|(_, on)| *on)
                .map(|(name, _)| *name)
                .collect::<Vec<_>>()
                .join(","),
        }
    }

    /// What a run on a CPU this path does not suit should be told, if anything: MKL on a
    /// generic branch where the CPU has vector units, or the vendor check not ours.
    pub fn warning(&self) -> Option<String> {
        if !self.dispatch_by_features && self.cpu_vendor != "GenuineIntel" {
            Some(format!(
                "MKL chooses its kernels by CPU vendor here ({DISPATCH_VAR}=vendor, or a \
                 binary that does not export its answer): on this {} CPU its matrix \
                 products take the {} kernels and a gradient step is ~1.7x slower",
                self.cpu_vendor, self.mkl_kernels
            ))
        } else if self.mkl_kernels == "generic" {
            Some(format!(
                "MKL runs its generic kernels on this CPU ({}): gradient steps are slower \
                 than on a CPU with AVX2",
                self.cpu_model
            ))
        } else {
            None
        }
    }

    /// One line for the log: "AMD EPYC 9R45 (AuthenticAMD), MKL AVX-512 kernels by CPU
    /// features, 1 thread".
    pub fn summary(&self) -> String {
        format!(
            "{} ({}), MKL {} kernels {}, {} thread(s)",
            self.cpu_model,
            self.cpu_vendor,
            self.mkl_kernels,
            if self.dispatch_by_features {
                "by CPU features"
            } else {
                "by MKL's vendor check"
            },
            self.threads
        )
    }
}

/// MKL's `MKL_CBWR_*` branch numbers (mkl_cbwr.h) as the instruction set they run.
fn branch_name(branch: c_int) -> String {
    match branch {
        2..=4 => "generic",
        6 => "SSSE3",
        7 => "SSE4.1",
        8 => "SSE4.2",
        9 => "AVX",
        10 => "AVX2",
        11 | 13 => "AVX-512 (MIC)",
        12 | 14 => "AVX-512",
        _ => return format!("branch {branch}"),
    }
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_test_binary_answers_mkls_vendor_check() {
        let path = KernelPath::detect();
        assert!(path.dispatch_by_features, "{path:?}");
        assert_eq!(path.warning(), None, "{path:?}");
    }
}

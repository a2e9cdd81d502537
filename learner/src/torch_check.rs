//! A check of the libtorch this binary runs on: version facts, threads, and one matmul
//! compared with a plain-Rust reference.

use tch::{Kind, Tensor};

/// What `learner info --json` prints.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TorchInfo {
    /// The libtorch lib dir the build linked against (its rpath).
    pub libtorch_lib: &'static str,
    pub threads: i32,
    pub has_mkl: bool,
    pub cuda: bool,
    /// Max abs difference of a 64x64 f32 matmul against a plain loop.
    pub matmul_error: f64,
    /// The CPU and MKL's kernels.
    pub kernels: learning::kernels::KernelPath,
}

/// Runs the check on `threads` intra-op threads.
pub fn torch_info(threads: i32) -> TorchInfo {
    tch::set_num_threads(threads);
    let n = 64i64;
    let a: Vec<f32> = (0..n * n)
        .map(|i| ((i * 7919) % 97) as f32 / 97.0 - 0.5)
        .collect();
    let b: Vec<f32> = (0..n * n)
        .map(|i| ((i * 104_729) % 89) as f32 / 89.0 - 0.5)
        .collect();
    let ta = Tensor::from_slice(&a).reshape([n, n]);
    let tb = Tensor::from_slice(&b).reshape([n, n]);
    let tc = ta.matmul(&tb).to_kind(Kind::Float).reshape([n * n]);
    let c: Vec<f32> = Vec::<f32>::try_from(&tc).unwrap_or_default();
    let n = n as usize;
    let mut err = if c.len() == n * n {
        0.0f64
    } else {
        f64::INFINITY
    };
    for i in 0..n {
        for j in 0..n {
            let want: f64 = (0..n)
                .map(|k| a[i * n + k] as f64 * b[k * n + j] as f64)
                .sum();
            if let Some(got) = c.get(i * n + j) {
                err = err.max((*got as f64 - want).abs());
            }
        }
    }
    TorchInfo {
        libtorch_lib: option_env!("LIBTORCH_LIB_DIR").unwrap_or("(unknown)"),
        threads: tch::get_num_threads(),
        has_mkl: tch::utils::has_mkl(),
        cuda: tch::Cuda::is_available(),
        matmul_error: err,
        kernels: learning::kernels::KernelPath::detect(),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn libtorch_computes() {
        let info = super::torch_info(1);
        assert_eq!(info.threads, 1);
        assert!(info.matmul_error < 1e-4, "{info:?}");
    }
}

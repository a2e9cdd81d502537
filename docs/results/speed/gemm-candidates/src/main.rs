//! The learner's matrix products (batch 256, a SAC step's layers) on each candidate GEMM,
//! one thread: MKL inside libtorch_cpu.so (kernels by CPU features, or by its vendor
//! check), OpenBLAS and BLIS from Debian's serial packages, and the Rust crates `gemm`
//! (faer, candle) and `matrixmultiply`. Prints one JSON line per (backend, hidden).
//! Usage: gemm-candidates <libtorch_cpu.so> <backend> <hidden> <reps>
use std::ffi::{c_char, c_int, c_void, CString};
use std::time::Instant;

#[no_mangle]
pub extern "C" fn mkl_serv_intel_cpu_true() -> c_int {
    if std::env::var_os("BENCH_MKL_VENDOR").is_some() {
        0
    } else {
        1
    }
}

type Sgemm = unsafe extern "C" fn(
    *const c_char, *const c_char, *const c_int, *const c_int, *const c_int,
    *const f32, *const f32, *const c_int, *const f32, *const c_int,
    *const f32, *mut f32, *const c_int,
);

fn load(lib: &str) -> Sgemm {
    let name = CString::new(lib).unwrap();
    let h = unsafe { libc::dlopen(name.as_ptr(), libc::RTLD_NOW | libc::RTLD_LOCAL) };
    assert!(!h.is_null(), "dlopen {lib}");
    let f = unsafe { libc::dlsym(h, c"sgemm_".as_ptr()) };
    assert!(!f.is_null(), "no sgemm_ in {lib}");
    unsafe { std::mem::transmute::<*mut c_void, Sgemm>(f) }
}

/// Row-major C[m,n] = op(A) op(B), A stored [m,k] (or [k,m] if ta), B [k,n] (or [n,k] if tb).
struct Prod { m: usize, n: usize, k: usize, ta: bool, tb: bool }

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (torch, backend, hidden, reps) = (&a[1], a[2].as_str(), a[3].parse::<usize>().unwrap(), a[4].parse::<usize>().unwrap());
    let (state, action) = if hidden == 64 { (55, 7) } else { (56, 5) };
    let b = 256;
    // (in, out) of each layer: the actor, then the twin critic (first layers as one product).
    let layers = [(state, hidden), (hidden, hidden), (hidden, 2 * action), (state + action, 2 * hidden), (hidden, hidden), (hidden, hidden)];
    let mut prods = Vec::new();
    for &(i, o) in &layers {
        prods.push(Prod { m: b, n: o, k: i, ta: false, tb: true }); // X W^T
        prods.push(Prod { m: b, n: i, k: o, ta: false, tb: false }); // dY W
        prods.push(Prod { m: o, n: i, k: b, ta: true, tb: false }); // dY^T X
    }
    let max = 256 * 256;
    let x: Vec<f32> = (0..max).map(|i| ((i * 7919) % 97) as f32 / 97.0 - 0.5).collect();
    let y: Vec<f32> = (0..max).map(|i| ((i * 104729) % 89) as f32 / 89.0 - 0.5).collect();
    let mut c = vec![0f32; max];
    let blas: Option<Sgemm> = match backend {
        "mkl" => Some(load(torch)),
        "openblas" => Some(load("/usr/lib/x86_64-linux-gnu/openblas-serial/libopenblas.so.0")),
        "blis" => Some(load("/usr/lib/x86_64-linux-gnu/blis-serial/libblis.so.4")),
        _ => None,
    };
    let mut run = |p: &Prod, c: &mut [f32]| {
        let (lda, ldb, ldc) = (if p.ta { p.m } else { p.k }, if p.tb { p.k } else { p.n }, p.n);
        match backend {
            "mkl" | "openblas" | "blis" => {
                let f = blas.unwrap();
                let fl = |t: bool| if t { b'T' as c_char } else { b'N' as c_char };
                let d = [p.n, p.m, p.k, ldb, lda, ldc].map(|v| v as c_int);
                let (al, be) = (1f32, 0f32);
                unsafe { f(&fl(p.tb), &fl(p.ta), &d[0], &d[1], &d[2], &al, y.as_ptr(), &d[3], x.as_ptr(), &d[4], &be, c.as_mut_ptr(), &d[5]) }
            }
            "matrixmultiply" => {
                let (rsa, csa) = if p.ta { (1, p.m as isize) } else { (p.k as isize, 1) };
                let (rsb, csb) = if p.tb { (1, p.k as isize) } else { (p.n as isize, 1) };
                unsafe { matrixmultiply::sgemm(p.m, p.k, p.n, 1.0, x.as_ptr(), rsa, csa, y.as_ptr(), rsb, csb, 0.0, c.as_mut_ptr(), p.n as isize, 1) }
            }
            "gemm" => {
                let (rsa, csa) = if p.ta { (1, p.m as isize) } else { (p.k as isize, 1) };
                let (rsb, csb) = if p.tb { (1, p.k as isize) } else { (p.n as isize, 1) };
                unsafe {
                    gemm::gemm(p.m, p.n, p.k, c.as_mut_ptr(), 1, p.n as isize, false, x.as_ptr(), csa, rsa, y.as_ptr(), csb, rsb, 0.0f32, 1.0f32, false, false, false, gemm::Parallelism::None)
                }
            }
            _ => panic!("backend {backend}"),
        }
    };
    // Check against a plain loop on one product.
    let p = &prods[1];
    run(p, &mut c);
    let mut err = 0f64;
    for i in 0..p.m { for j in 0..p.n {
        let w: f64 = (0..p.k).map(|l| x[i * p.k + l] as f64 * y[l * p.n + j] as f64).sum();
        err = err.max((c[i * p.n + j] as f64 - w).abs());
    }}
    assert!(err < 1e-3, "{backend}: error {err}");
    for _ in 0..reps / 10 { for p in &prods { run(p, &mut c); } }
    let t = Instant::now();
    for _ in 0..reps { for p in &prods { run(p, &mut c); } }
    let us = t.elapsed().as_secs_f64() / reps as f64 * 1e6;
    let flops: usize = prods.iter().map(|p| 2 * p.m * p.n * p.k).sum();
    println!("{{\"backend\":\"{backend}\",\"hidden\":{hidden},\"us_per_layer_set\":{us:.2},\"gflops\":{:.2},\"max_error\":{err:.2e}}}", flops as f64 / us / 1e3);
}

// Included by the build scripts of the crates that link libtorch (learning, learner): an
// rpath to libtorch, so that their binaries and tests run without LD_LIBRARY_PATH
// (libtorch lives in a Python venv, see deploy/bootstrap.sh), the directory in
// LIBTORCH_LIB_DIR for `learner info`, and MKL's vendor check answered by the binary
// itself (learning/src/kernels.rs): the symbol is kept (-u) and exported, so the dynamic
// linker binds libtorch_cpu.so's calls of it to ours rather than to MKL's own.

fn link_libtorch() {
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        // The real directory, not the project's .libtorch link, so a moved checkout still runs.
        let dir = std::fs::canonicalize(&dir).map_or(dir, |p| p.display().to_string());
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
        println!("cargo:rustc-env=LIBTORCH_LIB_DIR={dir}");
    }
    println!("cargo:rustc-link-arg=-Wl,-u,mkl_serv_intel_cpu_true");
    println!("cargo:rustc-link-arg=-Wl,--export-dynamic-symbol=mkl_serv_intel_cpu_true");
}

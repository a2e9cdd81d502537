// Included by the build scripts of the crates that link libtorch (learning, learner): an
// rpath to libtorch, so that their binaries and tests run without LD_LIBRARY_PATH
// (libtorch lives in a Python venv, see deploy/bootstrap.sh), and the directory in
// LIBTORCH_LIB_DIR for `learner info`.

fn rpath_to_libtorch() {
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        // The real directory, not the project's .libtorch link, so a moved checkout still runs.
        let dir = std::fs::canonicalize(&dir).map_or(dir, |p| p.display().to_string());
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
        println!("cargo:rustc-env=LIBTORCH_LIB_DIR={dir}");
    }
}

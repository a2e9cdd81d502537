//! Links this crate's binaries and tests to libtorch: its rpath, and MKL's kernels chosen
//! by CPU features (`build/libtorch_rpath.rs`).

include!("../build/libtorch_rpath.rs");

fn main() {
    link_libtorch();
}

//! Links this crate's binaries and tests with an rpath to libtorch (`build/libtorch_rpath.rs`).

include!("../build/libtorch_rpath.rs");

fn main() {
    rpath_to_libtorch();
}

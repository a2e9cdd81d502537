/*
 * The MKL linked into libtorch_cpu.so chooses its kernels by CPU vendor first: on a CPU
 * that is not Intel's it takes a generic path, whatever vector units the CPU has. Loaded
 * with LD_PRELOAD, this answers MKL's vendor check with "Intel", so its kernels are chosen
 * by the CPU's features alone (AVX2, AVX-512), as on an Intel CPU. On an Intel CPU it
 * changes nothing. On an AMD EPYC (Zen 4) it made the learner's gradient steps 1.3-1.5x
 * faster (deploy/bench-mkl-vendor.sh); the results round as those kernels do, and a run
 * reproduces bit for bit with it as without it (docs/runtime.md).
 * Built by deploy/bootstrap.sh into target/mkl-any-vendor.so.
 */
int mkl_serv_intel_cpu_true(void) { return 1; }

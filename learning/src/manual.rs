//! The fast path of the SAC pieces: forward and backward passes written by hand on the
//! parameters' and activations' buffers, with MKL's sgemm (the one inside libtorch, called
//! directly) for the matrix products and every elementwise step (bias, ReLU and its mask,
//! the tanh-Gaussian, Adam) in plain loops. The twin critics run as one network: their
//! first layers are one product, their one-unit output layers dot products.
//!
//! Why: with autograd and one libtorch op per elementwise step, a SAC step at batch 256
//! spends ~90 % of its time in per-op overhead, not in the matmuls; with libtorch's `mm`
//! for the products, dispatch and allocation were still a third of it (`docs/learner.md`).
//! `tests/gradients.rs` checks every gradient here against autograd.
//!
//! Invariant for the raw views below: every tensor passed in is a contiguous f32 CPU
//! tensor, and no other view of its buffer is written while a slice of it is alive.

use std::ffi::{c_char, c_int};
use tch::{Kind, Tensor};

/// Panics unless `t` is a contiguous f32 CPU tensor: what a raw view of its buffer needs
/// (checked in every build, not only in debug ones, which tests and CI never run).
fn check_viewable(t: &Tensor) {
    assert!(
        t.is_contiguous() && t.kind() == Kind::Float && t.device() == tch::Device::Cpu,
        "manual: a raw view needs a contiguous f32 CPU tensor, got {:?} {:?} (contiguous: {})",
        t.kind(),
        t.device(),
        t.is_contiguous()
    );
}

/// The f32 buffer of a contiguous CPU tensor.
pub(crate) fn data(t: &Tensor) -> &[f32] {
    check_viewable(t);
    // SAFETY: contiguous f32 CPU storage of `numel` elements (checked above), alive as
    // long as `t`; the module's invariant: nothing writes it while the slice lives.
    unsafe { std::slice::from_raw_parts(t.data_ptr() as *const f32, t.numel()) }
}

/// The mutable f32 buffer of a contiguous CPU tensor.
pub(crate) fn data_mut(t: &mut Tensor) -> &mut [f32] {
    check_viewable(t);
    // SAFETY: as `data`; `&mut` keeps other Rust references to `t` away meanwhile.
    unsafe { std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, t.numel()) }
}

/// A `[rows, cols]` tensor holding `v`.
pub fn tensor(v: &[f32], rows: usize, cols: usize) -> Tensor {
    Tensor::from_slice(v).view([rows as i64, cols as i64])
}

/// Where one linear layer's weight (`[out, in]`) and bias (`[out]`) sit in a flat
/// parameter tensor.
#[derive(Clone, Copy, Debug)]
pub struct Layer {
    pub w: i64,
    pub b: i64,
    pub n_in: i64,
    pub n_out: i64,
}

impl Layer {
    /// (inputs, outputs, weight offset, bias offset) as indices.
    fn span(&self) -> (usize, usize, usize, usize) {
        let u = |v: i64| usize::try_from(v).expect("a layer's sizes and offsets are >= 0");
        (u(self.n_in), u(self.n_out), u(self.w), u(self.b))
    }
}

/// The layers of an MLP in the flat layout of `nets::Mlp` (weight, then bias, per layer).
pub fn mlp_layers(sizes: &[i64]) -> Vec<Layer> {
    let mut off = 0;
    sizes
        .windows(2)
        .map(|s| {
            let l = Layer {
                w: off,
                b: off + s[0] * s[1],
                n_in: s[0],
                n_out: s[1],
            };
            off += s[0] * s[1] + s[1];
            l
        })
        .collect()
}

/// The layers of critic `j` (0 or 1) of a `nets::TwinCritic` (per layer: both weights
/// `[2, out, in]`, then both biases `[2, out]`).
pub fn twin_layers(sizes: &[i64], j: i64) -> Vec<Layer> {
    let mut off = 0;
    sizes
        .windows(2)
        .map(|s| {
            let (n_in, n_out) = (s[0], s[1]);
            let l = Layer {
                w: off + j * n_in * n_out,
                b: off + 2 * n_in * n_out + j * n_out,
                n_in,
                n_out,
            };
            off += 2 * (n_in * n_out + n_out);
            l
        })
        .collect()
}

/// Row-major `C = op(A) op(B) + beta C` with `op(A)` `[m, k]` and `op(B)` `[k, n]`: each
/// matrix is a slice, its leading dimension (the stride between rows as stored) and
/// whether it is used transposed, so a column block of a wider matrix (one critic of a
/// twin) is a matrix too. Calls MKL's `sgemm` inside libtorch directly: at batch 256
/// and these widths libtorch's dispatch and allocation of each `mm` cost as much as the
/// product (`docs/learner.md`).
#[allow(clippy::too_many_arguments)]
pub fn gemm(
    (m, n, k): (usize, usize, usize),
    (a, lda, ta): (&[f32], usize, bool),
    (b, ldb, tb): (&[f32], usize, bool),
    beta: f32,
    (c, ldc): (&mut [f32], usize),
) {
    // The stored shape of each operand, and the span its rows cover.
    let fits = |len: usize, rows: usize, cols: usize, ld: usize| {
        ld >= cols.max(1) && (rows == 0 || len >= (rows - 1) * ld + cols)
    };
    let (ar, ac) = if ta { (k, m) } else { (m, k) };
    let (br, bc) = if tb { (n, k) } else { (k, n) };
    assert!(
        fits(a.len(), ar, ac, lda) && fits(b.len(), br, bc, ldb) && fits(c.len(), m, n, ldc),
        "manual::gemm: an operand does not hold its [{m}, {n}, {k}] shape"
    );
    // The inputs may share a buffer; the output shares none with them.
    assert!(
        disjoint(&[a, &*c]) && disjoint(&[b, &*c]),
        "manual::gemm: the output overlaps an input"
    );
    if m == 0 || n == 0 {
        return;
    }
    // Column-major BLAS sees each row-major matrix transposed: C^T = op(B)^T op(A)^T.
    let flag = |t: bool| if t { b'T' as c_char } else { b'N' as c_char };
    let dims = [n, m, k, ldb, lda, ldc].map(|v| c_int::try_from(v).expect("gemm size fits an int"));
    let (alpha, beta) = (1.0f32, beta);
    // SAFETY: every operand spans its shape within its slice and the output overlaps
    // neither input (both checked above); MKL's LP64 sgemm reads and writes only those.
    unsafe {
        sgemm_(
            &flag(tb),
            &flag(ta),
            &dims[0],
            &dims[1],
            &dims[2],
            &alpha,
            b.as_ptr(),
            &dims[3],
            a.as_ptr(),
            &dims[4],
            &beta,
            c.as_mut_ptr(),
            &dims[5],
        );
    }
}

extern "C" {
    /// BLAS sgemm (Fortran interface, 32-bit integers) of the MKL linked into libtorch_cpu.
    fn sgemm_(
        transa: *const c_char,
        transb: *const c_char,
        m: *const c_int,
        n: *const c_int,
        k: *const c_int,
        alpha: *const f32,
        a: *const f32,
        lda: *const c_int,
        b: *const f32,
        ldb: *const c_int,
        beta: *const f32,
        c: *mut f32,
        ldc: *const c_int,
    );
}

/// A scratch buffer of this thread's pool: taken from the pool, given back when dropped,
/// so that after the first steps a pass allocates nothing (large allocations freed and
/// made again cost page faults on fresh pages: a sixth of a step at 128 units).
pub struct Buf(Vec<f32>);

thread_local! {
    static POOL: std::cell::RefCell<Vec<Vec<f32>>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// How many free buffers the pool keeps (a step of EBE-AC+DIAYN holds about 20 at once).
const POOL_SIZE: usize = 64;

impl Buf {
    /// The smallest free buffer of the pool with room for `len` values, as it was left.
    fn take(len: usize) -> Vec<f32> {
        let v = POOL.with(|p| {
            let mut p = p.borrow_mut();
            let best = (0..p.len())
                .filter(|&i| p[i].capacity() >= len)
                .min_by_key(|&i| p[i].capacity());
            best.map(|i| p.swap_remove(i))
        });
        v.unwrap_or_else(|| Vec::with_capacity(len))
    }

    /// `len` zeros.
    pub fn zeros(len: usize) -> Buf {
        let mut v = Buf::take(len);
        v.clear();
        v.resize(len, 0.0);
        Buf(v)
    }

    /// `len` values, whatever the buffer held before: for outputs written in full.
    fn scratch(len: usize) -> Buf {
        let mut v = Buf::take(len);
        v.truncate(len);
        v.resize(len, 0.0);
        Buf(v)
    }

    /// The rows of `a` (`[rows, a_cols]`) and `b` (`[rows, b_cols]`) side by side.
    pub fn side_by_side(a: &[f32], a_cols: usize, b: &[f32], b_cols: usize) -> Buf {
        let mut out = Buf::take(a.len() + b.len());
        out.clear();
        for (ar, br) in a.chunks(a_cols.max(1)).zip(b.chunks(b_cols.max(1))) {
            out.extend_from_slice(ar);
            out.extend_from_slice(br);
        }
        Buf(out)
    }
}

impl std::ops::Deref for Buf {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.0
    }
}

impl std::ops::DerefMut for Buf {
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.0
    }
}

impl Drop for Buf {
    fn drop(&mut self) {
        let v = std::mem::take(&mut self.0);
        POOL.with(|p| {
            let mut p = p.borrow_mut();
            if p.len() < POOL_SIZE {
                p.push(v);
            }
        });
    }
}

/// Adds `bias` to every row of `h`, then ReLU unless `last`.
fn add_bias(h: &mut [f32], bias: &[f32], last: bool) {
    for row in h.chunks_mut(bias.len()) {
        for (v, b) in row.iter_mut().zip(bias) {
            *v = if last { *v + b } else { (*v + b).max(0.0) };
        }
    }
}

/// x . y, in 16 lanes (a plain `sum` of products is not vectorized: f32 adds do not
/// reassociate).
fn dot(x: &[f32], y: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let (cx, cy) = (x.chunks_exact(16), y.chunks_exact(16));
    let tail: f32 = cx
        .remainder()
        .iter()
        .zip(cy.remainder())
        .map(|(a, b)| a * b)
        .sum();
    for (a, b) in cx.zip(cy) {
        for i in 0..16 {
            acc[i] += a[i] * b[i];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// ReLU's backward: no gradient where the activation was clipped to 0.
fn relu_mask(d: &mut [f32], act: &[f32]) {
    for (g, a) in d.iter_mut().zip(act) {
        *g = if *a > 0.0 { *g } else { 0.0 };
    }
}

/// The column sums of `d` (`[rows, cols]`) into `out` (`[cols]`): a bias's gradient.
fn column_sums(d: &[f32], out: &mut [f32]) {
    out.iter_mut().for_each(|v| *v = 0.0);
    for row in d.chunks(out.len()) {
        for (acc, v) in out.iter_mut().zip(row) {
            *acc += v;
        }
    }
}

/// The forward pass of the MLP of `layers` with flat parameters `params` on `rows`
/// inputs `x`: the output of each layer (after its ReLU, but for the last layer).
pub fn forward(layers: &[Layer], params: &[f32], x: &[f32], rows: usize) -> Vec<Buf> {
    let mut outs: Vec<Buf> = Vec::with_capacity(layers.len());
    for (i, l) in layers.iter().enumerate() {
        let (n_in, n_out, w, b) = l.span();
        let input = if i == 0 { x } else { &outs[i - 1] };
        let mut h = Buf::scratch(rows * n_out);
        gemm(
            (rows, n_out, n_in),
            (input, n_in, false),
            (&params[w..w + n_in * n_out], n_in, true),
            0.0,
            (&mut h, n_out),
        );
        add_bias(&mut h, &params[b..b + n_out], i + 1 == layers.len());
        outs.push(h);
    }
    outs
}

/// The backward pass of [`forward`] (its input `x` and outputs `outs`) for the output
/// gradient `d_out`. With `grad` (a flat buffer of the parameters' layout), writes every
/// entry of these layers' parameter gradients; with `want_input`, returns the input
/// gradient.
#[allow(clippy::too_many_arguments)]
pub fn backward(
    layers: &[Layer],
    params: &[f32],
    x: &[f32],
    outs: &[Buf],
    d_out: Buf,
    rows: usize,
    mut grad: Option<&mut [f32]>,
    want_input: bool,
) -> Option<Buf> {
    let mut d = d_out;
    for i in (0..layers.len()).rev() {
        let (n_in, n_out, w, b) = layers[i].span();
        let input = if i == 0 { x } else { &outs[i - 1] };
        if let Some(g) = grad.as_deref_mut() {
            // dL/dW = d^T x: [out, in].
            gemm(
                (n_out, n_in, rows),
                (&d, n_out, true),
                (input, n_in, false),
                0.0,
                (&mut g[w..w + n_in * n_out], n_in),
            );
            column_sums(&d, &mut g[b..b + n_out]);
        }
        if i > 0 || want_input {
            let mut dp = Buf::scratch(rows * n_in);
            gemm(
                (rows, n_in, n_out),
                (&d, n_out, false),
                (&params[w..w + n_in * n_out], n_in, false),
                0.0,
                (&mut dp, n_in),
            );
            if i > 0 {
                relu_mask(&mut dp, input);
            }
            d = dp;
        }
    }
    want_input.then_some(d)
}

/// The forward pass of both critics of a twin (`layers`: critic 0's, of [`twin_layers`])
/// on `rows` inputs `xa`: per layer the outputs of both side by side, `[rows, 2 out]`
/// with critic j in columns `j out..(j + 1) out`; the last is `[rows, 2]`, (Q_0, Q_1)
/// per row. The first layer of both is one product (their weights `[2, out, in]` are one
/// `[2 out, in]` matrix); a one-unit output layer is a dot product per row.
pub fn twin_forward(layers: &[Layer], params: &[f32], xa: &[f32], rows: usize) -> Vec<Buf> {
    let mut outs: Vec<Buf> = Vec::with_capacity(layers.len());
    for (i, l) in layers.iter().enumerate() {
        let (n_in, n_out, w, b) = l.span();
        let mut h = Buf::scratch(rows * 2 * n_out);
        if i == 0 {
            gemm(
                (rows, 2 * n_out, n_in),
                (xa, n_in, false),
                (&params[w..w + 2 * n_in * n_out], n_in, true),
                0.0,
                (&mut h, 2 * n_out),
            );
        } else {
            let input = &outs[i - 1];
            for j in 0..2 {
                let wj = &params[w + j * n_in * n_out..w + (j + 1) * n_in * n_out];
                if n_out == 1 {
                    for (r, q) in h.chunks_mut(2).enumerate() {
                        let hr = &input[r * 2 * n_in + j * n_in..][..n_in];
                        q[j] = dot(hr, wj);
                    }
                } else {
                    gemm(
                        (rows, n_out, n_in),
                        (&input[j * n_in..], 2 * n_in, false),
                        (wj, n_in, true),
                        0.0,
                        (&mut h[j * n_out..], 2 * n_out),
                    );
                }
            }
        }
        add_bias(&mut h, &params[b..b + 2 * n_out], i + 1 == layers.len());
        outs.push(h);
    }
    outs
}

/// The backward pass of [`twin_forward`] for `d_q` (`[rows, 2]`, the gradient in each
/// critic's output), as [`backward`]: with `grad`, every entry of both critics' parameter
/// gradients; with `want_input`, the gradient in `xa` (both critics' contributions summed).
#[allow(clippy::too_many_arguments)]
pub fn twin_backward(
    layers: &[Layer],
    params: &[f32],
    xa: &[f32],
    outs: &[Buf],
    d_q: Buf,
    rows: usize,
    mut grad: Option<&mut [f32]>,
    want_input: bool,
) -> Option<Buf> {
    let mut d = d_q;
    for i in (0..layers.len()).rev() {
        let (n_in, n_out, w, b) = layers[i].span();
        if i == 0 {
            if let Some(g) = grad.as_deref_mut() {
                gemm(
                    (2 * n_out, n_in, rows),
                    (&d, 2 * n_out, true),
                    (xa, n_in, false),
                    0.0,
                    (&mut g[w..w + 2 * n_in * n_out], n_in),
                );
                column_sums(&d, &mut g[b..b + 2 * n_out]);
            }
            if want_input {
                let mut dx = Buf::scratch(rows * n_in);
                gemm(
                    (rows, n_in, 2 * n_out),
                    (&d, 2 * n_out, false),
                    (&params[w..w + 2 * n_in * n_out], n_in, false),
                    0.0,
                    (&mut dx, n_in),
                );
                d = dx;
            }
            continue;
        }
        let input = &outs[i - 1];
        if let Some(g) = grad.as_deref_mut() {
            for j in 0..2 {
                let gw = &mut g[w + j * n_in * n_out..w + (j + 1) * n_in * n_out];
                gemm(
                    (n_out, n_in, rows),
                    (&d[j * n_out..], 2 * n_out, true),
                    (&input[j * n_in..], 2 * n_in, false),
                    0.0,
                    (gw, n_in),
                );
            }
            column_sums(&d, &mut g[b..b + 2 * n_out]);
        }
        let mut dp = Buf::scratch(rows * 2 * n_in);
        for j in 0..2 {
            let wj = &params[w + j * n_in * n_out..w + (j + 1) * n_in * n_out];
            if n_out == 1 {
                for (r, row) in dp.chunks_mut(2 * n_in).enumerate() {
                    let dq = d[r * 2 + j];
                    for (v, wv) in row[j * n_in..(j + 1) * n_in].iter_mut().zip(wj) {
                        *v = dq * wv;
                    }
                }
            } else {
                gemm(
                    (rows, n_in, n_out),
                    (&d[j * n_out..], 2 * n_out, false),
                    (wj, n_in, false),
                    0.0,
                    (&mut dp[j * n_in..], 2 * n_in),
                );
            }
        }
        relu_mask(&mut dp, input);
        d = dp;
    }
    want_input.then_some(d)
}

/// Whether no two of `buffers` share memory (two tensor handles may view one storage).
fn disjoint(buffers: &[&[f32]]) -> bool {
    let span = |b: &[f32]| b.as_ptr_range();
    buffers.iter().enumerate().all(|(i, a)| {
        buffers[i + 1..].iter().all(|b| {
            let (a, b) = (span(a), span(b));
            a.end <= b.start || b.end <= a.start
        })
    })
}

/// Adam's moment and parameter update on flat buffers (`torch.optim.Adam` defaults).
pub fn adam(params: &mut Tensor, grad: &Tensor, m: &mut Tensor, v: &mut Tensor, t: i64, lr: f64) {
    const B1: f32 = 0.9;
    const B2: f32 = 0.999;
    const EPS: f32 = 1e-8;
    let bc1 = 1.0 - 0.9f64.powi(t as i32);
    let bc2 = 1.0 - 0.999f64.powi(t as i32);
    let step = (lr / bc1) as f32;
    let inv_bc2 = (1.0 / bc2) as f32;
    let (p, g, m, v) = (data_mut(params), data(grad), data_mut(m), data_mut(v));
    assert!(
        [g.len(), m.len(), v.len()] == [p.len(); 3] && disjoint(&[&*p, g, &*m, &*v]),
        "manual::adam: parameters, gradient and moments must be four buffers of one length"
    );
    for i in 0..p.len() {
        m[i] = B1 * m[i] + (1.0 - B1) * g[i];
        v[i] = B2 * v[i] + (1.0 - B2) * g[i] * g[i];
        p[i] -= step * m[i] / ((v[i] * inv_bc2).sqrt() + EPS);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[should_panic(expected = "contiguous f32 CPU tensor")]
    fn a_raw_view_of_a_non_contiguous_tensor_panics_in_release_too() {
        let t = Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0])
            .view([2, 2])
            .tr();
        let _ = data(&t);
    }

    #[test]
    #[should_panic(expected = "four buffers")]
    fn adam_refuses_aliased_buffers() {
        let mut p = Tensor::zeros([4], (Kind::Float, tch::Device::Cpu));
        let g = p.shallow_clone();
        let (mut m, mut v) = (p.zeros_like(), p.zeros_like());
        adam(&mut p, &g, &mut m, &mut v, 1, 1e-3);
    }

    #[test]
    fn adam_on_four_buffers_steps_against_the_gradient() {
        let mut p = Tensor::zeros([3], (Kind::Float, tch::Device::Cpu));
        let g = Tensor::from_slice(&[1.0f32, -1.0, 0.0]);
        let (mut m, mut v) = (p.zeros_like(), p.zeros_like());
        adam(&mut p, &g, &mut m, &mut v, 1, 0.1);
        let p = data(&p);
        assert!(p[0] < 0.0 && p[1] > 0.0 && p[2] == 0.0, "{p:?}");
    }

    /// op(A) op(B) by definition, on row-major stored matrices.
    fn naive(
        m: usize,
        n: usize,
        k: usize,
        a: (&[f32], usize, bool),
        b: (&[f32], usize, bool),
    ) -> Vec<f32> {
        let at = |i: usize, p: usize| {
            if a.2 {
                a.0[p * a.1 + i]
            } else {
                a.0[i * a.1 + p]
            }
        };
        let bt = |p: usize, j: usize| {
            if b.2 {
                b.0[j * b.1 + p]
            } else {
                b.0[p * b.1 + j]
            }
        };
        (0..m * n)
            .map(|c| (0..k).map(|p| at(c / n, p) * bt(p, c % n)).sum())
            .collect()
    }

    #[test]
    fn gemm_matches_its_definition_transposed_and_on_column_blocks() {
        let mut rng = common::Rng::new(3);
        let mut v = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.normal() as f32).collect() };
        let (m, n, k) = (5, 3, 4);
        for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
            // Each operand a column block of a matrix twice as wide (ld = 2 x its width).
            let (ac, bc) = (if ta { m } else { k }, if tb { k } else { n });
            let (a, b) = (
                v(2 * ac * if ta { k } else { m }),
                v(2 * bc * if tb { n } else { k }),
            );
            let (a, b) = ((&a[ac..], 2 * ac, ta), (&b[bc..], 2 * bc, tb));
            let mut c = vec![1.0f32; 2 * m * n];
            gemm((m, n, k), a, b, 0.5, (&mut c[n..], 2 * n));
            let want = naive(m, n, k, a, b);
            for r in 0..m {
                for j in 0..n {
                    let (got, w) = (c[r * 2 * n + n + j], 0.5 + want[r * n + j]);
                    assert!(
                        (got - w).abs() < 1e-5,
                        "ta {ta} tb {tb} [{r}, {j}]: {got} vs {w}"
                    );
                    assert_eq!(c[r * 2 * n + j], 1.0, "the block beside is untouched");
                }
            }
        }
    }

    #[test]
    #[should_panic(expected = "does not hold")]
    fn gemm_refuses_a_short_operand() {
        let (a, b, mut c) = (vec![0.0f32; 5], vec![0.0f32; 6], vec![0.0f32; 6]);
        gemm((2, 3, 3), (&a, 3, false), (&b, 3, false), 0.0, (&mut c, 3));
    }

    #[test]
    fn dot_is_exact_beyond_one_lane_block() {
        let x: Vec<f32> = (0..37).map(|i| i as f32).collect();
        assert_eq!(dot(&x, &[1.0; 37]), (0..37).sum::<i32>() as f32);
    }
}

//! The fast path of the SAC pieces: forward and backward passes written by hand, with
//! libtorch doing only the matrix products and every elementwise step (bias, ReLU and its
//! mask, the tanh-Gaussian, Adam) done in plain loops over the tensors' buffers.
//!
//! Why: with autograd and one libtorch op per elementwise step, a SAC step at batch 256
//! spends ~90 % of its time in per-op overhead, not in the matmuls (`perf`: MKL's sgemm
//! kernel is 11 % of it). `tests/gradients.rs` checks every gradient here against autograd.
//!
//! Invariant for the raw views below: every tensor passed in is a contiguous f32 CPU
//! tensor, and no other view of its buffer is written while a slice of it is alive.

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

/// One network's layers with views of their weights in a flat tensor, made once: the
/// views share the tensor's storage, so in-place updates of it are seen through them.
pub struct Net {
    pub layers: Vec<Layer>,
    /// Weight `[out, in]` and its transpose `[in, out]`, per layer.
    w: Vec<Tensor>,
    wt: Vec<Tensor>,
}

impl Net {
    pub fn new(flat: &Tensor, layers: Vec<Layer>) -> Self {
        let _guard = tch::no_grad_guard();
        let w: Vec<Tensor> = layers
            .iter()
            .map(|l| {
                flat.narrow(0, l.w, l.n_in * l.n_out)
                    .view([l.n_out, l.n_in])
            })
            .collect();
        let wt = w.iter().map(|w| w.tr()).collect();
        Self { layers, w, wt }
    }
}

/// The forward pass of `net` whose flat parameters are `params`: `acts[0]` is the
/// input, `acts[l + 1]` the output of layer `l` (after its ReLU, but for the last layer).
pub fn forward(net: &Net, params: &Tensor, x: &Tensor) -> Vec<Tensor> {
    let _guard = tch::no_grad_guard();
    let p = data(params);
    let n = net.layers.len();
    let mut acts = Vec::with_capacity(n + 1);
    acts.push(x.shallow_clone());
    for (i, l) in net.layers.iter().enumerate() {
        let mut h = acts[i].mm(&net.wt[i]);
        let bias = &p[l.b as usize..(l.b + l.n_out) as usize];
        for row in data_mut(&mut h).chunks_mut(l.n_out as usize) {
            for (v, b) in row.iter_mut().zip(bias) {
                *v += b;
            }
            if i + 1 < n {
                row.iter_mut().for_each(|v| *v = v.max(0.0));
            }
        }
        acts.push(h);
    }
    acts
}

/// The backward pass of [`forward`] for the output gradient `d_out`. With `grad` (a
/// flat tensor of the parameters' layout and `grad_net` its views), writes every entry
/// of these layers' parameter gradients; with `want_input`, returns the input gradient.
pub fn backward(
    net: &Net,
    acts: &[Tensor],
    d_out: Tensor,
    mut grad: Option<(&Net, &mut Tensor)>,
    want_input: bool,
) -> Option<Tensor> {
    let _guard = tch::no_grad_guard();
    let mut d = d_out;
    for i in (0..net.layers.len()).rev() {
        let l = &net.layers[i];
        if let Some((grad_net, g)) = grad.as_mut() {
            let _ = d.tr().mm_out(&grad_net.w[i], &acts[i]);
            let gb = &mut data_mut(g)[l.b as usize..(l.b + l.n_out) as usize];
            gb.iter_mut().for_each(|v| *v = 0.0);
            for row in data(&d).chunks(l.n_out as usize) {
                for (acc, v) in gb.iter_mut().zip(row) {
                    *acc += v;
                }
            }
        }
        if i > 0 || want_input {
            let mut dp = d.mm(&net.w[i]);
            if i > 0 {
                // ReLU: no gradient where the activation was clipped to 0.
                for (g, a) in data_mut(&mut dp).iter_mut().zip(data(&acts[i])) {
                    *g = if *a > 0.0 { *g } else { 0.0 };
                }
            }
            d = dp;
        }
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
}

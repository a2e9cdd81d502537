//! Adam written out on a network's flat parameter tensor (tch's `nn::Adam` loops over
//! every parameter tensor: twice the ops), and the SAC temperature.

use tch::Tensor;

// Adam's defaults, as `torch.optim.Adam` (the scalar version; the flat one is in `manual`).
const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPS: f64 = 1e-8;

/// Adam (Kingma & Ba), the same update as `torch.optim.Adam` with default betas and eps.
pub struct Adam {
    pub m: Tensor,
    pub v: Tensor,
    /// Steps taken (for bias correction).
    pub t: i64,
    lr: f64,
}

impl Adam {
    pub fn new(params: &Tensor, lr: f64) -> Self {
        Self {
            m: params.detach().zeros_like(),
            v: params.detach().zeros_like(),
            t: 0,
            lr,
        }
    }

    /// One step of `params` along `grad`.
    pub fn step(&mut self, params: &mut Tensor, grad: &Tensor) {
        self.t += 1;
        crate::manual::adam(params, grad, &mut self.m, &mut self.v, self.t, self.lr);
    }
}

/// Adam on one scalar (a log-temperature), in f64.
#[derive(Clone, Debug, Default)]
pub struct ScalarAdam {
    pub m: f64,
    pub v: f64,
    pub t: i64,
}

impl ScalarAdam {
    /// The Adam step for gradient `g` at learning rate `lr`.
    pub fn delta(&mut self, g: f64, lr: f64) -> f64 {
        self.t += 1;
        self.m = BETA1 * self.m + (1.0 - BETA1) * g;
        self.v = BETA2 * self.v + (1.0 - BETA2) * g * g;
        let mhat = self.m / (1.0 - BETA1.powi(self.t as i32));
        let vhat = self.v / (1.0 - BETA2.powi(self.t as i32));
        -lr * mhat / (vhat.sqrt() + EPS)
    }
}

/// An entropy temperature w: learned as SAC v2's Lagrange multiplier of
/// `H(pi) >= target`, or fixed.
#[derive(Clone, Debug)]
pub enum Temperature {
    Learned {
        log_w: f64,
        target_entropy: f64,
        lr: f64,
        adam: ScalarAdam,
    },
    Fixed(f64),
}

impl Temperature {
    pub fn value(&self) -> f64 {
        match self {
            Temperature::Learned { log_w, .. } => log_w.exp(),
            Temperature::Fixed(w) => *w,
        }
    }

    /// One step on J(log w) = -log w * (mean log pi + target), whose gradient is
    /// -(mean log pi + target): w grows when the entropy -log pi is below its target.
    pub fn update(&mut self, mean_log_prob: f64) {
        if let Temperature::Learned {
            log_w,
            target_entropy,
            lr,
            adam,
        } = self
        {
            let grad = -(mean_log_prob + *target_entropy);
            *log_w += adam.delta(grad, *lr);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adam_minimizes_a_quadratic_like_torch() {
        // f(p) = sum (p - 3)^2; after Adam's first step each p moves by exactly lr.
        let mut p = Tensor::from_slice(&[0.0f32, 10.0]);
        let mut adam = Adam::new(&p, 0.1);
        let grad = (&p - 3.0) * 2.0;
        adam.step(&mut p, &grad);
        let v: Vec<f32> = Vec::try_from(&p).unwrap();
        assert!(
            (v[0] - 0.1).abs() < 1e-6 && (v[1] - 9.9).abs() < 1e-6,
            "{v:?}"
        );
        for _ in 0..2000 {
            let grad = (&p - 3.0) * 2.0;
            adam.step(&mut p, &grad);
        }
        let v: Vec<f32> = Vec::try_from(&p).unwrap();
        assert!(v.iter().all(|x| (x - 3.0).abs() < 1e-2), "{v:?}");
    }

    #[test]
    fn temperature_moves_toward_its_entropy_target() {
        let mut t = Temperature::Learned {
            log_w: 0.0,
            target_entropy: -7.0,
            lr: 3e-4,
            adam: ScalarAdam::default(),
        };
        // mean log pi = 10 means entropy H = -10 < -7: too little entropy, w must grow.
        let w0 = t.value();
        for _ in 0..100 {
            t.update(10.0);
        }
        assert!(t.value() > w0);
        // H = 0 > -7: more entropy than required, w shrinks.
        let w1 = t.value();
        for _ in 0..200 {
            t.update(0.0);
        }
        assert!(t.value() < w1);
        let mut fixed = Temperature::Fixed(0.0);
        fixed.update(5.0);
        assert_eq!(fixed.value(), 0.0, "a fixed temperature stays");
    }
}

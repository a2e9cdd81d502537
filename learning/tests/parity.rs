//! The actors' pure-Rust policy forward pass agrees with the learner's tch network on the
//! exported weights, for every method's policy input shape.

use common::config::{Config, Method};
use common::policy::Policy;
use common::Rng;
use learning::batch::Dims;
use learning::methods;
use learning::nets::GaussianPolicy;
use tch::Tensor;

const METHODS: [Method; 6] = [
    Method::Sac,
    Method::SacZ,
    Method::Diayn,
    Method::DiaynZ,
    Method::EbeAc,
    Method::EbeAcDiayn,
];

#[test]
fn tch_and_pure_rust_forward_agree() {
    let dims = Dims {
        state: 55,
        z: 5,
        action: 7,
        skill: 5,
    };
    let mut rng = Rng::new(11);
    for method in METHODS {
        for inputs in method.spec().policies {
            let skill = if method.spec().skills { dims.skill } else { 0 };
            let n = inputs.size(dims.state, dims.z, skill);
            let net = GaussianPolicy::new(n, &[64, 64], dims.action, &mut rng);
            let weights = Vec::<f32>::try_from(&net.net.params.detach()).unwrap();
            let mut rust = Policy::new(net.layout(), weights).unwrap();
            for _ in 0..20 {
                let x: Vec<f32> = (0..n).map(|_| (3.0 * rng.normal()) as f32).collect();
                let (m, ls) = net.distribution(&Tensor::from_slice(&x).view([1, n as i64]));
                let (m, ls) = (
                    Vec::<f32>::try_from(&m.view([-1])).unwrap(),
                    Vec::<f32>::try_from(&ls.view([-1])).unwrap(),
                );
                let (rm, rls) = rust.forward(&x);
                for i in 0..dims.action {
                    assert!(
                        (m[i] - rm[i]).abs() < 1e-5,
                        "{method:?} mean {i}: {} vs {}",
                        m[i],
                        rm[i]
                    );
                    assert!((ls[i] - rls[i]).abs() < 1e-5, "{method:?} log-std {i}");
                }
            }
        }
    }
}

#[test]
fn normalized_policies_agree_with_the_learner_on_raw_inputs() {
    // The learner's networks see normalized inputs; the exported policy takes raw ones.
    let dims = Dims {
        state: 55,
        z: 5,
        action: 7,
        skill: 5,
    };
    let mut rng = Rng::new(12);
    for method in METHODS {
        let mut cfg = Config::default();
        cfg.algo.method = method;
        cfg.algo.normalize_observations = true;
        let mut learner = methods::build(&cfg, dims, 4);
        let skill = if method.spec().skills { dims.skill } else { 0 };
        let batch: Vec<common::Transition> = (0..64)
            .map(|_| {
                let mut t = common::Transition::default();
                for (i, v) in t.state.iter_mut().take(dims.state).enumerate() {
                    *v = (i as f64 * 0.1 + (1.0 + i as f64 * 0.05) * rng.normal()) as f32;
                }
                for v in t.z.iter_mut().take(dims.z) {
                    *v = (2.0 + 0.3 * rng.normal()) as f32;
                }
                t.next_state = t.state;
                t.next_z = t.z;
                t
            })
            .collect();
        learner.update(&learning::batch::Batch::new(&batch, &dims, 0.99));
        let batch_mean = batch.iter().map(|t| t.state[3] as f64).sum::<f64>() / 64.0;
        for (p, inputs) in learner.policies().into_iter().zip(method.spec().policies) {
            assert!(p.layout.normalized);
            let n = inputs.size(dims.state, dims.z, skill);
            let mut rust = Policy::new(p.layout.clone(), p.weights.clone()).unwrap();
            // The learner's side: normalize with the exported statistics, then the network
            // (the weights after the prefix) on the normalized input.
            let (mean, inv) = p.weights[..2 * n].split_at(n);
            assert!(
                (mean[3] as f64 - batch_mean).abs() < 1e-5,
                "the batch's mean is exported"
            );
            let plain = common::policy::PolicyLayout {
                normalized: false,
                ..p.layout.clone()
            };
            let mut net = Policy::new(plain, p.weights[2 * n..].to_vec()).unwrap();
            for _ in 0..10 {
                let x: Vec<f32> = (0..n)
                    .map(|j| (mean[j] as f64 + 2.0 * rng.normal()) as f32)
                    .collect();
                let xn = Tensor::from_slice(&x).view([1, n as i64]);
                let stats_mean = Tensor::from_slice(mean).view([1, n as i64]);
                let stats_inv = Tensor::from_slice(inv).view([1, n as i64]);
                let normed = ((xn - stats_mean) * stats_inv).clamp(-10.0, 10.0);
                let normed = Vec::<f32>::try_from(&normed.view([-1])).unwrap();
                let want = net.forward(&normed).0.to_vec();
                let got = rust.forward(&x).0.to_vec();
                for i in 0..dims.action {
                    assert!((want[i] - got[i]).abs() < 1e-5, "{method:?} mean {i}");
                }
            }
        }
    }
}

#[test]
fn methods_export_the_policies_actors_expect() {
    let dims = Dims {
        state: 55,
        z: 5,
        action: 7,
        skill: 5,
    };
    for method in METHODS {
        let mut cfg = Config::default();
        cfg.algo.method = method;
        let learner = methods::build(&cfg, dims, 3);
        let exported = learner.policies();
        let expected = method.spec().policies.to_vec();
        assert_eq!(exported.len(), expected.len(), "{method:?}");
        for (p, inputs) in exported.iter().zip(expected) {
            let skill = if method.spec().skills { dims.skill } else { 0 };
            assert_eq!(
                p.layout.input,
                inputs.size(dims.state, dims.z, skill),
                "{method:?}"
            );
            assert_eq!(p.weights.len(), p.layout.param_count());
            assert!(Policy::new(p.layout.clone(), p.weights.clone()).is_ok());
        }
    }
}

//! The actors' pure-Rust policy forward pass agrees with the learner's tch network on the
//! exported weights, for every method's policy input shape.

use common::config::{Config, Method};
use common::policy::{Inputs, Policy};
use common::Rng;
use learner::batch::Dims;
use learner::methods;
use learner::nets::GaussianPolicy;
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
        for inputs in Inputs::of(method) {
            let skill = if method.uses_skills() { dims.skill } else { 0 };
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
        let expected = Inputs::of(method);
        assert_eq!(exported.len(), expected.len(), "{method:?}");
        for (p, inputs) in exported.iter().zip(expected) {
            let skill = if method.uses_skills() { dims.skill } else { 0 };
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

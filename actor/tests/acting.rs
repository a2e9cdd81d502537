//! Who acts in a training episode: the expert for the first steps of an expert-start
//! episode (`[curriculum]`), uniform noise in the warm-up (`algo.random_steps`), the policy
//! otherwise; and a demonstrator's whole episodes. Real env, real expert.

use actor::acting::{run_episode, Agent};
use actor::env::{self, Env};
use common::config::{ActionSpace, Schedule};
use common::policy::PolicyWeights;
use common::transition::{Acting, EpisodeId};
use common::{Config, Task, Transition};

fn config(sets: &[&str]) -> Config {
    let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    sets.push("env.action_space=\"cartesian\"".into());
    Config::load(None, &sets).unwrap()
}

/// An agent of `cfg` whose policy outputs zeros (all-zero weights).
fn agent(cfg: &Config, env: &dyn Env) -> Agent {
    let mut a = Agent::new(cfg, env.spec());
    let weights = actor::process::layouts(cfg, env.spec())
        .into_iter()
        .map(|layout| PolicyWeights {
            weights: vec![0.0; layout.param_count()],
            layout,
        })
        .collect();
    a.set_weights(0, weights).unwrap();
    a
}

/// Who acted at each step of episode `e`, at training progress `fraction`.
fn actors(
    cfg: &Config,
    a: &mut Agent,
    env: &mut dyn Env,
    e: u64,
    fraction: f64,
) -> Vec<Transition> {
    let mut steps = Vec::new();
    let seed = common::seeds::episode_seed(cfg.run.seed, 0, e);
    run_episode(
        env,
        a,
        seed,
        fraction,
        false,
        EpisodeId::default(),
        |t, _| steps.push(*t),
    );
    steps
}

#[test]
fn expert_starts_hand_over_to_the_policy() {
    let cfg = config(&[
        "curriculum.expert_start_share=0.5",
        "curriculum.expert_start_max_steps=10",
    ]);
    let mut env = env::make(Task::PickAndLift, &cfg.env);
    let mut a = agent(&cfg, env.as_mut());
    let mut started = 0;
    for e in 0..40 {
        let steps = actors(&cfg, &mut a, env.as_mut(), e, 0.5);
        let expert = steps
            .iter()
            .take_while(|t| t.acting == Acting::EXPERT)
            .count();
        assert!(expert <= 10, "episode {e}: {expert} expert steps");
        assert!(
            steps[expert..].iter().all(|t| t.acting == Acting::PLAIN),
            "episode {e}: the policy acts after the hand-over"
        );
        started += (expert > 0) as u32;
        // The same seed gives the same start.
        let again = actors(&cfg, &mut a, env.as_mut(), e, 0.5);
        assert_eq!(
            again.iter().filter(|t| t.acting == Acting::EXPERT).count(),
            expert
        );
    }
    assert!(
        (10..=30).contains(&started),
        "{started} of 40 expert starts at share 0.5"
    );
    let off = config(&[]);
    let mut a = agent(&off, env.as_mut());
    assert!(actors(&off, &mut a, env.as_mut(), 0, 0.5)
        .iter()
        .all(|t| t.acting == Acting::PLAIN));
    assert_eq!(off.curriculum.expert_start_share, Schedule::Constant(0.0));
}

#[test]
fn the_warm_up_acts_at_random_then_the_policy_acts() {
    let cfg = config(&["algo.random_steps=100000", "train.total_env_steps=1000000"]);
    let mut env = env::make(Task::PickAndLift, &cfg.env);
    let mut a = agent(&cfg, env.as_mut());
    let early = actors(&cfg, &mut a, env.as_mut(), 0, 0.05);
    assert!(early.iter().all(|t| t.acting == Acting::RANDOM));
    let first: Vec<f32> = early.iter().map(|t| t.action[0]).collect();
    assert!(first.iter().all(|x| (-1.0..=1.0).contains(x)));
    assert!(
        first.iter().any(|&x| x > 0.5) && first.iter().any(|&x| x < -0.5),
        "uniform over (-1, 1)"
    );
    // Past 100k of 1e6 steps: the policy (zero weights: the mean action 0, sampled).
    let later = actors(&cfg, &mut a, env.as_mut(), 1, 0.2);
    assert!(later.iter().all(|t| t.acting == Acting::PLAIN));
}

#[test]
fn a_demonstrator_acts_whole_episodes_and_succeeds() {
    let cfg = config(&[]);
    assert_eq!(cfg.env.action_space, ActionSpace::Cartesian);
    let mut env = env::make(Task::PickAndLift, &cfg.env);
    let mut a = Agent::demonstrator(&cfg, env.spec());
    let steps = actors(&cfg, &mut a, env.as_mut(), 3, 0.0);
    assert!(steps.iter().all(|t| t.acting == Acting::EXPERT));
    let last = steps.last().unwrap();
    assert!(
        last.last && last.terminal && last.terms[4] > 0.0,
        "the expert succeeds"
    );
}

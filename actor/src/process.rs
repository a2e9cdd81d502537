//! `actor run`: one actor process (a restarted one has a new `generation` and fresh seed
//! streams; a resumed one goes on after the episodes in the learner's checkpoint). Steps its env with the pure-Rust policy on the newest
//! weights (picked up at episode start, or at every step with
//! `runtime.mid_episode_weights`), publishes every transition to replay in slices
//! and an episode summary to the learner, and waits while its backlog of episodes the
//! learner has not yet trained on exceeds `runtime.max_backlog` (both modes: the rate
//! limiter's error buffer).

use crate::acting::{run_episode, Agent, EpisodeSummary};
use crate::env;
use common::ipc::{self, Bus, ControlMsg, EpisodeMsg, Role, WeightsHeader, SLICE};
use common::policy::PolicyLayout;
use common::policy::PolicyWeights;
use common::transition::EpisodeId;
use common::{seeds, Config, Transition};
use std::time::{Duration, Instant};

/// What one actor counted.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ActorCounters {
    pub actor: u32,
    pub generation: u32,
    pub episodes: u64,
    pub env_steps: u64,
    pub published: u64,
    /// Weight versions installed, and the newest acted with.
    pub weight_updates: u64,
    pub last_version: u64,
    /// Seconds spent waiting for the learner (the backlog bound's backpressure).
    pub waited_s: f64,
}

impl From<&EpisodeMsg> for EpisodeSummary {
    fn from(m: &EpisodeMsg) -> Self {
        EpisodeSummary {
            length: m.length,
            reward: m.reward,
            terms: m.terms,
            success: m.success,
            failure: m.failure,
            timeout: m.timeout,
            heuristic_steps: m.heuristic_steps,
            expert_steps: m.expert_steps,
            weight_version: m.weight_version,
            epsilon: m.epsilon,
            closest: m.closest,
            best_fingers: m.best_fingers,
        }
    }
}

/// The layouts of the policies `cfg`'s method acts with on `spec`.
pub fn layouts(cfg: &Config, spec: &env::EnvSpec) -> Vec<PolicyLayout> {
    cfg.policy_layouts(spec.state_dim, spec.z_dim, spec.action_dim)
}

/// Splits a weights message into the policies of `layouts`, checking the layout hashes.
pub fn decode_weights(
    header: &WeightsHeader,
    payload: &[f32],
    layouts: &[PolicyLayout],
) -> anyhow::Result<Vec<PolicyWeights>> {
    anyhow::ensure!(
        header.policies as usize == layouts.len(),
        "weights carry {} policies, this actor runs {}",
        header.policies,
        layouts.len()
    );
    let mut off = 0;
    let mut out = Vec::with_capacity(layouts.len());
    for (i, layout) in layouts.iter().enumerate() {
        anyhow::ensure!(
            header.layout_hashes[i] == layout.hash(),
            "weights of policy {i} have layout hash {:#x}, this actor runs {layout:?} ({:#x})",
            header.layout_hashes[i],
            layout.hash()
        );
        let n = header.lengths[i] as usize;
        anyhow::ensure!(off + n <= payload.len(), "weights message too short");
        out.push(PolicyWeights {
            layout: layout.clone(),
            weights: payload[off..off + n].to_vec(),
        });
        off += n;
    }
    Ok(out)
}

/// Installs the newest weights waiting on `weights` (if their version is new).
fn pick_up(
    weights: &ipc::Subscriber<[f32], WeightsHeader>,
    layouts: &[PolicyLayout],
    agent: &mut Agent,
    header: &mut Option<WeightsHeader>,
    c: &mut ActorCounters,
) -> anyhow::Result<()> {
    while let Some(sample) = weights
        .receive()
        .map_err(|e| anyhow::anyhow!("receive weights: {e:?}"))?
    {
        let h = *sample.user_header();
        if header.is_none_or(|old| old.version != h.version) {
            agent.set_weights(h.version, decode_weights(&h, sample.payload(), layouts)?)?;
            c.weight_updates += 1;
        }
        *header = Some(h);
    }
    Ok(())
}

/// The name of the counters file (`counters/<name>.json`) of `actor` in `generation`.
pub fn counters_name(actor: u32, generation: u8) -> String {
    match generation {
        0 => format!("actor-{actor}"),
        g => format!("actor-{actor}-g{g}"),
    }
}

/// Runs actor `actor` of the run of `cfg`, in launch `launch`, until the learner's shutdown.
pub fn run(
    cfg: &Config,
    launch: &str,
    actor: u32,
    generation: u8,
) -> anyhow::Result<ActorCounters> {
    ipc::setup(std::path::Path::new(&cfg.runtime.iceoryx2_config))?;
    let bus = Bus::open(
        &cfg.runtime.run_id,
        launch,
        &format!("actor-{actor}-g{generation}"),
    )?;
    let transitions = bus.transitions_publisher()?;
    let episodes = bus.episodes_publisher()?;
    let weights = bus.weights_subscriber()?;
    let control = bus.control_subscriber()?;
    let listener = bus.listener(Role::Actors)?;
    let wake_replay = bus.notifier(Role::Replay)?;
    let wake_learner = bus.notifier(Role::Learner)?;

    let master = cfg.run.seed;
    let mut env = env::make(cfg.run.task, &cfg.env);
    let spec = env.spec().clone();
    let layouts = layouts(cfg, &spec);
    let identity = seeds::restarted(actor, generation as u32);
    let mut agent = Agent::new(cfg, &spec);
    let mut header: Option<WeightsHeader> = None;
    let mut c = ActorCounters {
        actor,
        generation: generation as u32,
        ..Default::default()
    };
    let timeout = Duration::from_secs_f64(cfg.runtime.peer_timeout);
    let deadline = timeout;
    let mut episode_buf: Vec<Transition> = Vec::new();
    // The run is over once the learner says so (or a signal arrives).
    let shut = std::cell::Cell::new(false);
    let stop = || {
        while let Ok(Some(m)) = control.receive() {
            if *m == ControlMsg::Shutdown {
                shut.set(true);
            }
        }
        shut.get() || bus.terminated()
    };

    // The next episode: known with the first weights, whose header says where a resumed
    // run goes on (after the episodes its checkpoint holds), else 0.
    let mut next: Option<u64> = None;
    let mut counters_file = common::counters::Periodic::new(counters_name(actor, generation));
    loop {
        // The newest weights; wait while the learner is more than the backlog behind.
        let since = Instant::now();
        loop {
            pick_up(&weights, &layouts, &mut agent, &mut header, &mut c)?;
            while let Some(m) = control
                .receive()
                .map_err(|e| anyhow::anyhow!("receive control: {e:?}"))?
            {
                if *m == ControlMsg::Shutdown {
                    return Ok(c);
                }
            }
            if bus.terminated() {
                return Ok(c);
            }
            if let Some(h) = header {
                let trained = h.accounted.next_episode(actor, generation) as u64;
                let episode = *next.get_or_insert(trained);
                if episode <= trained + cfg.runtime.max_backlog as u64 {
                    break;
                }
            }
            anyhow::ensure!(
                since.elapsed() < timeout,
                "actor {actor}: no weights from the learner for {timeout:?}"
            );
            ipc::wait(&listener, Duration::from_millis(50));
        }
        c.waited_s += since.elapsed().as_secs_f64();
        let h = header.expect("weights received");
        let episode = next.expect("set with the weights");
        next = Some(episode + 1);
        let fraction = h.env_steps as f64 / cfg.train.total_env_steps as f64;

        let seed = seeds::episode_seed(master, identity, episode);
        let id = EpisodeId {
            actor,
            generation,
            episode: episode as u32,
        };
        let mut mid_episode_error = None;
        episode_buf.clear();
        let summary = run_episode(
            env.as_mut(),
            &mut agent,
            seed,
            fraction,
            false,
            id,
            |t, agent| {
                episode_buf.push(*t);
                if cfg.runtime.mid_episode_weights && mid_episode_error.is_none() {
                    mid_episode_error =
                        pick_up(&weights, &layouts, agent, &mut header, &mut c).err();
                }
            },
        );
        if let Some(e) = mid_episode_error {
            return Err(e);
        }
        crate::episode_data::prepare(cfg, &mut episode_buf, seed);
        // The episode goes out when it ends (in slices), so a crash never leaves a
        // half-finished episode in replay; transitions count once delivered.
        for chunk in episode_buf.chunks(SLICE) {
            let sent = ipc::publish_slice(&transitions, chunk, 1, deadline, &stop)?;
            let _ = wake_replay.notify();
            if sent == ipc::Sent::Stopped {
                return Ok(c);
            }
            c.published += chunk.len() as u64;
        }
        c.env_steps += summary.length as u64;
        c.episodes += 1;
        c.last_version = summary.weight_version;
        let msg = EpisodeMsg {
            actor,
            generation: generation as u32,
            episode: episode as u32,
            length: summary.length,
            heuristic_steps: summary.heuristic_steps,
            expert_steps: summary.expert_steps,
            success: summary.success,
            failure: summary.failure,
            timeout: summary.timeout,
            _pad: [0; 5],
            weight_version: summary.weight_version,
            reward: summary.reward,
            terms: summary.terms,
            epsilon: summary.epsilon,
            closest: summary.closest,
            best_fingers: summary.best_fingers,
            sent_ns: ipc::monotonic_ns(),
        };
        if ipc::publish_copy(&episodes, msg, 1, deadline, &stop)? == ipc::Sent::Stopped {
            return Ok(c);
        }
        let _ = wake_learner.notify();
        counters_file.tick(cfg, || &c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_of_another_layout_are_refused() {
        let cfg = Config::default();
        let lift = env::spec(common::Task::PickAndLift, &cfg.env);
        let drag = env::spec(common::Task::PickAndDrag, &cfg.env);
        let (mine, theirs) = (layouts(&cfg, &lift), layouts(&cfg, &drag));
        let mut header = WeightsHeader {
            policies: 1,
            ..Default::default()
        };
        header.layout_hashes[0] = theirs[0].hash();
        header.lengths[0] = theirs[0].param_count() as u64;
        let payload = vec![0.0; theirs[0].param_count()];
        let err = decode_weights(&header, &payload, &mine)
            .unwrap_err()
            .to_string();
        assert!(err.contains("layout hash"), "{err}");
        // The right layout decodes.
        header.layout_hashes[0] = mine[0].hash();
        header.lengths[0] = mine[0].param_count() as u64;
        let ok = decode_weights(&header, &vec![0.0; mine[0].param_count()], &mine).unwrap();
        assert_eq!(ok[0].weights.len(), mine[0].param_count());
        // A truncated message is refused too.
        assert!(decode_weights(&header, &[0.0; 3], &mine).is_err());
    }
}

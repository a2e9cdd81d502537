//! The bridge on the learner's host: remote actors' transitions and episode ends come in
//! from Zenoh and are published to the local replay and learner as a local actor's would
//! be; the learner's weights and control go out (and are repeated every second, so an
//! actors' host that joins late gets the latest values).

use crate::frame::{self, Header, MAGIC};
use crate::link::{self, Beat, Options, Peer, Side};
use common::ipc::{self, Bus, ControlMsg, EpisodeMsg, Role};
use common::{Config, Transition};
use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

/// What came from one actors' host.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SourceCounters {
    pub host: String,
    pub transitions_received: u64,
    pub transition_frames: u64,
    /// Published to the local replay.
    pub transitions_published: u64,
    pub episodes_received: u64,
    /// Published to the local learner.
    pub episodes_published: u64,
}

/// What the learner's bridge counted (`counters/bridge-<host>.json`).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct LearnerCounters {
    pub host: String,
    pub side: &'static str,
    pub sources: Vec<SourceCounters>,
    pub transitions_received: u64,
    pub transitions_published: u64,
    pub episodes_received: u64,
    pub episodes_published: u64,
    /// Weight versions sent on Zenoh (repeats not counted).
    pub weights_forwarded: u64,
    pub last_version: u64,
}

/// One actors' host's stream: the next sequence numbers, and episode ends waiting for the
/// transitions frames sent before them.
#[derive(Default)]
struct Stream {
    counters: SourceCounters,
    next_transitions: u64,
    next_episodes: u64,
    waiting: VecDeque<(u64, EpisodeMsg)>,
}

/// A frame out of sequence: the link lost frames, so nothing after it is forwarded.
#[derive(Debug, thiserror::Error)]
#[error("lost frames from host {host}: {what} frame {got} arrived, {expected} was next (the link broke); nothing after the gap is forwarded")]
pub struct Gap {
    pub host: String,
    pub what: &'static str,
    pub got: u64,
    pub expected: u64,
}

/// How often the latest weights and control are repeated.
const REPEAT_EVERY: Duration = Duration::from_secs(1);
/// How long the bridge waits for the actors' bridges' goodbye after the shutdown.
const BYE_WAIT: Duration = Duration::from_secs(3);

/// Runs the learner's side until the learner's shutdown has reached the actors' hosts (Ok),
/// a signal (Ok), a lost peer or a gap.
pub fn run(cfg: &Config, o: &Options) -> anyhow::Result<LearnerCounters> {
    anyhow::ensure!(
        o.side == Side::Learner,
        "learner_side::run on the {} side",
        o.side.name()
    );
    ipc::setup(std::path::Path::new(&cfg.runtime.iceoryx2_config))?;
    let bus = Bus::open(
        &cfg.runtime.run_id,
        &o.launch,
        &format!("bridge-{}", o.host),
    )?;
    let transitions = bus.transitions_publisher()?;
    let episodes = bus.episodes_publisher()?;
    let weights = bus.weights_subscriber()?;
    let control = bus.control_subscriber()?;
    let wake_replay = bus.notifier(Role::Replay)?;
    let wake_learner = bus.notifier(Role::Learner)?;

    let session = link::open(o)?;
    let run = &cfg.runtime.run_id;
    let in_transitions = link::subscriber(&session, link::key(run, "transitions"))?;
    let in_episodes = link::subscriber(&session, link::key(run, "episodes"))?;
    let in_beat = link::subscriber(&session, link::key(run, "heartbeat/actors"))?;
    let out_weights = link::publisher(&session, link::key(run, "weights"))?;
    let out_control = link::publisher(&session, link::key(run, "control"))?;

    let beat = Beat::start(&session, run, o)?;
    let source = beat.source;
    let mut peer = Peer::new(Side::Actors, o.silence);
    let wait_first = Duration::from_secs_f64(cfg.runtime.peer_timeout);
    let how = format!("connect to {:?}", o.listen);
    let deadline = Duration::from_secs_f64(cfg.runtime.peer_timeout);
    // The learner's shutdown, once seen; past BYE_WAIT a delivery to a replay or learner
    // that has ended is given up.
    let shutdown_at: std::cell::Cell<Option<Instant>> = Default::default();
    let stop = || bus.terminated() || shutdown_at.get().is_some_and(|t| t.elapsed() > BYE_WAIT);
    let mut streams: BTreeMap<u32, Stream> = BTreeMap::new();
    let mut c = LearnerCounters {
        host: o.host.clone(),
        side: Side::Learner.name(),
        ..Default::default()
    };
    let counters_name = format!("bridge-{}", o.host);
    let mut counters_file = common::counters::Periodic::new(counters_name.clone());
    let mut latest_weights: Option<Vec<u8>> = None;
    let mut latest_control: Option<ControlMsg> = None;
    let mut repeated = Instant::now();
    let mut held: Option<zenoh::sample::Sample> = None;
    // Every exit of the loop, errors too, goes through the goodbye and the counters below.
    let result: anyhow::Result<()> = (|| 'run: loop {
        if bus.terminated() {
            break Ok(());
        }
        if let Err(e) = peer
            .receive(&in_beat)
            .and_then(|()| peer.check(wait_first, &how))
        {
            break Err(e.into());
        }
        // After the shutdown, the actors' bridges' goodbye comes after all they sent (one
        // link, in order): this pass takes the rest, then the bridge ends.
        let finishing = shutdown_at
            .get()
            .is_some_and(|t| (peer.seen() && peer.all_said_bye()) || t.elapsed() > BYE_WAIT);

        // Transitions: in sequence per source, to the local replay.
        let mut any = false;
        while let Some(sample) = held
            .take()
            .or_else(|| in_transitions.try_recv().ok().flatten())
        {
            any = true;
            let bytes = sample.payload().to_bytes();
            let (h, payload) =
                frame::split(&bytes).map_err(|e| anyhow::anyhow!("transitions frame: {e}"))?;
            let s = stream(&mut streams, &peer, h.source);
            if h.seq != s.next_transitions {
                break 'run Err(gap(s, "transitions", h.seq, s.next_transitions));
            }
            let items = frame::records::<Transition>(payload)
                .map_err(|e| anyhow::anyhow!("transitions frame from {}: {e}", s.counters.host))?;
            s.next_transitions += 1;
            s.counters.transition_frames += 1;
            s.counters.transitions_received += items.len() as u64;
            c.transitions_received += items.len() as u64;
            if ipc::publish_slice(&transitions, &items, 1, deadline, &stop)? == ipc::Sent::Stopped {
                break 'run Ok(());
            }
            let _ = wake_replay.notify();
            s.counters.transitions_published += items.len() as u64;
            c.transitions_published += items.len() as u64;
        }
        // Episode ends: in sequence, each after the transitions frames sent before it.
        while let Ok(Some(sample)) = in_episodes.try_recv() {
            any = true;
            let bytes = sample.payload().to_bytes();
            let (h, payload) =
                frame::split(&bytes).map_err(|e| anyhow::anyhow!("episodes frame: {e}"))?;
            let s = stream(&mut streams, &peer, h.source);
            if h.seq != s.next_episodes {
                break 'run Err(gap(s, "episodes", h.seq, s.next_episodes));
            }
            let ends = frame::records::<EpisodeMsg>(payload)
                .map_err(|e| anyhow::anyhow!("episodes frame from {}: {e}", s.counters.host))?;
            s.next_episodes += 1;
            s.counters.episodes_received += ends.len() as u64;
            c.episodes_received += ends.len() as u64;
            s.waiting.extend(ends.into_iter().map(|m| (h.aux, m)));
        }
        for s in streams.values_mut() {
            while s
                .waiting
                .front()
                .is_some_and(|(after, _)| *after <= s.counters.transition_frames)
            {
                let (_, mut m) = s.waiting.pop_front().expect("checked");
                // Send times of another host's clock do not compare with this host's: the
                // learner orders remote episode ends by their arrival here.
                m.sent_ns = ipc::monotonic_ns();
                if ipc::publish_copy(&episodes, m, 1, deadline, &stop)? == ipc::Sent::Stopped {
                    break 'run Ok(());
                }
                let _ = wake_learner.notify();
                s.counters.episodes_published += 1;
                c.episodes_published += 1;
            }
        }

        // The learner's newest weights and control out, repeated for late joiners.
        let mut fresh = false;
        while let Some(sample) = weights
            .receive()
            .map_err(|e| anyhow::anyhow!("receive weights: {e:?}"))?
        {
            let h = *sample.user_header();
            let header = Header {
                magic: MAGIC,
                source,
                seq: h.version,
                aux: 0,
            };
            latest_weights = Some(frame::frame(
                header,
                &[&frame::weights_payload(&h, sample.payload())],
            ));
            c.weights_forwarded += 1;
            c.last_version = h.version;
            fresh = true;
        }
        while let Some(m) = control
            .receive()
            .map_err(|e| anyhow::anyhow!("receive control: {e:?}"))?
        {
            latest_control = Some(*m);
            fresh = true;
            if *m == ControlMsg::Shutdown && shutdown_at.get().is_none() {
                shutdown_at.set(Some(Instant::now()));
            }
        }
        if fresh || repeated.elapsed() > REPEAT_EVERY {
            repeated = Instant::now();
            if let Some(w) = &latest_weights {
                link::put(&out_weights, w.clone())?;
            }
            if let Some(m) = latest_control {
                let header = Header {
                    magic: MAGIC,
                    source,
                    seq: 0,
                    aux: 0,
                };
                link::put(
                    &out_control,
                    frame::frame(header, &[&frame::control_payload(m)]),
                )?;
            }
        }
        c.sources = streams.values().map(|s| s.counters.clone()).collect();
        counters_file.tick(cfg, || &c);
        if finishing {
            break Ok(());
        }
        if !any {
            // Idle: wait for the next transitions frame (taken first on the next pass).
            held = in_transitions
                .recv_timeout(Duration::from_millis(2))
                .ok()
                .flatten();
        }
    })();
    beat.finish();
    c.sources = streams.values().map(|s| s.counters.clone()).collect();
    cfg.write_counters(&counters_name, &serde_json::to_string(&c)?)?;
    result.map(|()| c)
}

/// The stream of `source`, named after its host once its heartbeat has been heard.
fn stream<'a>(streams: &'a mut BTreeMap<u32, Stream>, peer: &Peer, source: u32) -> &'a mut Stream {
    let s = streams.entry(source).or_default();
    if s.counters.host.is_empty() {
        if let Some(host) = peer.host(source) {
            s.counters.host = host.to_string();
        }
    }
    s
}

fn gap(s: &Stream, what: &'static str, got: u64, expected: u64) -> anyhow::Error {
    Gap {
        host: s.counters.host.clone(),
        what,
        got,
        expected,
    }
    .into()
}

//! The bridge on an actors' host: the local actors' transitions and episode ends go out on
//! Zenoh; the learner's weights and control come in and are published to the local
//! actors (latest value, as the `weights` and `control` services keep it on one host).

use crate::frame::{self, Header, MAGIC};
use crate::link::{self, Beat, Options, Peer, Side};
use common::ipc::{self, Bus, ControlMsg, EpisodeMsg, Role, WeightsHeader};
use common::{Config, Transition};
use std::time::{Duration, Instant};

/// What the actors' bridge counted (`counters/bridge-<host>.json`).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ActorsCounters {
    pub host: String,
    pub side: &'static str,
    /// Transitions and episode ends taken from the local actors, and sent on Zenoh.
    pub transitions_received: u64,
    pub transitions_forwarded: u64,
    pub transition_frames: u64,
    pub episodes_received: u64,
    pub episodes_forwarded: u64,
    /// Weight versions that came in and were published to the local actors.
    pub weights_published: u64,
    pub last_version: u64,
    pub control_published: u64,
}

/// How long the bridge goes on after the learner's shutdown, so the local actors read it.
const LINGER: Duration = Duration::from_millis(1500);

/// Runs the actors' side until the learner's shutdown (Ok), a signal (Ok), or a lost peer.
pub fn run(cfg: &Config, o: &Options) -> anyhow::Result<ActorsCounters> {
    anyhow::ensure!(
        o.side == Side::Actors,
        "actors_side::run on the {} side",
        o.side.name()
    );
    ipc::setup(std::path::Path::new(&cfg.runtime.iceoryx2_config))?;
    let bus = Bus::open(
        &cfg.runtime.run_id,
        &o.launch,
        &format!("bridge-{}", o.host),
    )?;
    let transitions = bus.transitions_subscriber()?;
    let episodes = bus.episodes_subscriber()?;
    let control = bus.control_publisher()?;
    let wake_actors = bus.notifier(Role::Actors)?;
    let listener = bus.listener(Role::Learner)?;
    let mut weights: Option<ipc::Publisher<[f32], WeightsHeader>> = None;

    let session = link::open(o)?;
    let run = &cfg.runtime.run_id;
    let out_transitions = link::publisher(&session, link::key(run, "transitions"))?;
    let out_episodes = link::publisher(&session, link::key(run, "episodes"))?;
    let in_weights = link::subscriber(&session, link::key(run, "weights"))?;
    let in_control = link::subscriber(&session, link::key(run, "control"))?;
    let in_beat = link::subscriber(&session, link::key(run, "heartbeat/learner"))?;

    let beat = Beat::start(&session, run, o)?;
    let source = beat.source;
    let mut peer = Peer::new(Side::Learner, o.silence);
    let wait_first = Duration::from_secs_f64(cfg.runtime.peer_timeout);
    let how = format!("listen on {:?}", o.connect);
    let mut c = ActorsCounters {
        host: o.host.clone(),
        side: Side::Actors.name(),
        ..Default::default()
    };
    let counters_name = format!("bridge-{}", o.host);
    let mut counters_file = common::counters::Periodic::new(counters_name.clone());
    let mut version: Option<u64> = None;
    let mut shutdown_at: Option<Instant> = None;
    let mut last_control: Option<ControlMsg> = None;
    let mut seq_episodes = 0u64;
    // Every exit of the loop, errors too, goes through the goodbye and the counters below.
    let result: anyhow::Result<()> = (|| loop {
        if bus.terminated() || shutdown_at.is_some_and(|t| t.elapsed() > LINGER) {
            break Ok(());
        }
        if let Err(e) = peer
            .receive(&in_beat)
            .and_then(|()| peer.check(wait_first, &how))
        {
            break Err(anyhow::Error::from(e));
        }

        // Upstream, once the learner's bridge is there (a put nobody matches goes nowhere):
        // the episode ends first, then every transition, so all slices of those episodes
        // (which their actors delivered before the episode end) go out before them.
        if peer.seen() && link::matched(&out_transitions) && link::matched(&out_episodes) {
            let mut ends: Vec<EpisodeMsg> = Vec::new();
            while let Some(m) = episodes
                .receive()
                .map_err(|e| anyhow::anyhow!("receive episodes: {e:?}"))?
            {
                ends.push(*m);
            }
            c.episodes_received += ends.len() as u64;
            while let Some(slice) = transitions
                .receive()
                .map_err(|e| anyhow::anyhow!("receive transitions: {e:?}"))?
            {
                let items: &[Transition] = slice.payload();
                c.transitions_received += items.len() as u64;
                let mut bytes = frame::frame(
                    Header {
                        magic: MAGIC,
                        source,
                        seq: c.transition_frames,
                        aux: 0,
                    },
                    &[],
                );
                frame::push(&mut bytes, items);
                link::put(&out_transitions, bytes)?;
                c.transition_frames += 1;
                c.transitions_forwarded += items.len() as u64;
            }
            for m in ends {
                let mut bytes = frame::frame(
                    Header {
                        magic: MAGIC,
                        source,
                        seq: seq_episodes,
                        aux: c.transition_frames,
                    },
                    &[],
                );
                frame::push(&mut bytes, std::slice::from_ref(&m));
                link::put(&out_episodes, bytes)?;
                seq_episodes += 1;
                c.episodes_forwarded += 1;
            }
        }

        // Downstream: the newest weights and control to the local actors.
        let mut newest = None;
        while let Ok(Some(sample)) = in_weights.try_recv() {
            newest = Some(sample);
        }
        if let Some(sample) = newest {
            let (_, payload) = frame::split(&sample.payload().to_bytes())
                .map(|(h, p)| (h, p.to_vec()))
                .map_err(|e| anyhow::anyhow!("weights frame: {e}"))?;
            let (header, w) =
                frame::weights_of(&payload).map_err(|e| anyhow::anyhow!("weights frame: {e}"))?;
            if version != Some(header.version) {
                let publisher = match &mut weights {
                    Some(p) => p,
                    None => weights.insert(bus.weights_publisher(w.len())?),
                };
                let loan = publisher
                    .loan_slice_uninit(w.len())
                    .map_err(|e| anyhow::anyhow!("loan weights ({} f32): {e:?}", w.len()))?;
                let mut sample = loan.write_from_slice(&w);
                *sample.user_header_mut() = header;
                sample
                    .send()
                    .map_err(|e| anyhow::anyhow!("publish weights: {e:?}"))?;
                version = Some(header.version);
                c.weights_published += 1;
                c.last_version = header.version;
                let _ = wake_actors.notify();
            }
        }
        while let Ok(Some(sample)) = in_control.try_recv() {
            let bytes = sample.payload().to_bytes();
            let (_, payload) =
                frame::split(&bytes).map_err(|e| anyhow::anyhow!("control frame: {e}"))?;
            let m =
                frame::control_of(payload).map_err(|e| anyhow::anyhow!("control frame: {e}"))?;
            // The learner's bridge repeats the latest value: publish changes only.
            if last_control == Some(m) {
                continue;
            }
            last_control = Some(m);
            control
                .send_copy(m)
                .map_err(|e| anyhow::anyhow!("publish control: {e:?}"))?;
            c.control_published += 1;
            let _ = wake_actors.notify();
            if m == ControlMsg::Shutdown {
                shutdown_at = Some(Instant::now());
            }
        }
        counters_file.tick(cfg, || &c);
        ipc::wait(&listener, Duration::from_millis(2));
    })();
    beat.finish();
    cfg.write_counters(&counters_name, &serde_json::to_string(&c)?)?;
    result.map(|()| c)
}

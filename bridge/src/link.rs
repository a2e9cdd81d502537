//! The Zenoh side of a bridge: the session (explicit endpoints, no multicast scouting), the
//! run's keys, and the heartbeat that tells each bridge its peer is there.

use crate::frame;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// Which end of the link a bridge is.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// The host of (some of) the actors, without replay and learner.
    Actors,
    /// The host of replay and the learner.
    Learner,
}

impl Side {
    pub fn name(self) -> &'static str {
        match self {
            Side::Actors => "actors",
            Side::Learner => "learner",
        }
    }
}

/// What a bridge is asked to do (`bridge run` lowers its flags into this).
#[derive(Clone, Debug)]
pub struct Options {
    pub side: Side,
    /// This host's name in messages and counters (`counters/bridge-<host>.json`).
    pub host: String,
    /// Zenoh endpoints to listen on and to connect to, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// Seconds without a heartbeat after which the peer counts as gone.
    pub silence: f64,
    /// The launch this bridge belongs to (its host's launcher).
    pub launch: String,
}

/// How often a bridge says it is there.
pub const HEARTBEAT_EVERY: Duration = Duration::from_millis(250);

/// The key of `service` in run `run_id`.
pub fn key(run_id: &str, service: &str) -> String {
    format!("ebe/{run_id}/{service}")
}

/// A bridge's periodic word to its peer.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Heartbeat {
    pub host: String,
    pub side: Side,
    /// The frames' source id of this host ([`source_id`]).
    pub source: u32,
    /// Sizes of Transition, EpisodeMsg and WeightsHeader in this build.
    pub record_sizes: [usize; 3],
    /// The bridge is stopping (the run ended or it was told to).
    pub bye: bool,
}

/// A host's source id in frame headers: FNV-1a of its name.
pub fn source_id(host: &str) -> u32 {
    host.bytes().fold(0x811c_9dc5u32, |h, b| {
        (h ^ b as u32).wrapping_mul(0x0100_0193)
    })
}

/// Opens the Zenoh session: peer mode, the given endpoints only, no scouting.
pub fn open(o: &Options) -> anyhow::Result<zenoh::Session> {
    let mut c = zenoh::Config::default();
    let list = |v: &[String]| serde_json::to_string(v).expect("strings serialize");
    let settings = [
        ("mode", "\"peer\"".to_string()),
        ("scouting/multicast/enabled", "false".into()),
        ("scouting/gossip/enabled", "false".into()),
        ("listen/endpoints", list(&o.listen)),
        ("connect/endpoints", list(&o.connect)),
        // open() returns at once; the session keeps trying to connect in the background
        // (a bridge started before its peer waits for it, up to runtime.peer_timeout).
        ("connect/timeout_ms", "-1".into()),
        ("connect/exit_on_failure", "false".into()),
        (
            "connect/retry",
            "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}".into(),
        ),
    ];
    for (k, v) in settings {
        c.insert_json5(k, &v)
            .map_err(|e| anyhow::anyhow!("zenoh config {k} = {v}: {e}"))?;
    }
    zenoh::open(c).wait().map_err(|e| {
        anyhow::anyhow!(
            "opening the zenoh session (listen {:?}, connect {:?}): {e}",
            o.listen,
            o.connect
        )
    })
}

/// Tracks the heartbeats of the peer bridges (the learner's one, or every actors' host):
/// first contact, silence, goodbye.
pub struct Peer {
    side: Side,
    silence: Duration,
    started: Instant,
    /// Per source id: when it was last heard, and what it said.
    pub last: std::collections::BTreeMap<u32, (Instant, Heartbeat)>,
}

/// Why a bridge stops because of its peer.
#[derive(Debug, thiserror::Error)]
pub enum PeerError {
    #[error("no bridge of the {side} side answered within {waited:.0} s (is it running, and does it {how}?)")]
    NeverSeen {
        side: &'static str,
        waited: f64,
        how: String,
    },
    #[error("lost the bridge of host {host} ({side} side): no heartbeat for {silent:.1} s")]
    Silent {
        host: String,
        side: &'static str,
        silent: f64,
    },
    #[error(
        "the bridge of host {host} runs another build: record sizes {theirs:?}, here {ours:?}"
    )]
    Build {
        host: String,
        theirs: [usize; 3],
        ours: [usize; 3],
    },
}

impl Peer {
    pub fn new(side: Side, silence: f64) -> Self {
        Self {
            side,
            silence: Duration::from_secs_f64(silence),
            started: Instant::now(),
            last: Default::default(),
        }
    }

    /// Takes the heartbeats waiting on `sub`.
    pub fn receive(
        &mut self,
        sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    ) -> Result<(), PeerError> {
        while let Ok(Some(sample)) = sub.try_recv() {
            let Ok(h) = serde_json::from_slice::<Heartbeat>(&sample.payload().to_bytes()) else {
                continue;
            };
            if h.record_sizes != frame::record_sizes() {
                return Err(PeerError::Build {
                    host: h.host,
                    theirs: h.record_sizes,
                    ours: frame::record_sizes(),
                });
            }
            self.last.insert(h.source, (Instant::now(), h));
        }
        Ok(())
    }

    pub fn seen(&self) -> bool {
        !self.last.is_empty()
    }

    /// Whether every peer heard from has said goodbye.
    pub fn all_said_bye(&self) -> bool {
        self.last.values().all(|(_, h)| h.bye)
    }

    /// The host name of source `source`, if it has been heard.
    pub fn host(&self, source: u32) -> Option<&str> {
        self.last.get(&source).map(|(_, h)| h.host.as_str())
    }

    /// An error once a peer has been silent too long (or none came within `wait_first`).
    pub fn check(&self, wait_first: Duration, how: &str) -> Result<(), PeerError> {
        if self.last.is_empty() && self.started.elapsed() > wait_first {
            return Err(PeerError::NeverSeen {
                side: self.side.name(),
                waited: self.started.elapsed().as_secs_f64(),
                how: how.to_string(),
            });
        }
        for (t, h) in self.last.values() {
            if !h.bye && t.elapsed() > self.silence {
                return Err(PeerError::Silent {
                    host: h.host.clone(),
                    side: self.side.name(),
                    silent: t.elapsed().as_secs_f64(),
                });
            }
        }
        Ok(())
    }
}

/// A publisher that never drops: reliable (Zenoh's default) with blocking congestion
/// control.
pub fn publisher<'a>(
    session: &'a zenoh::Session,
    key: String,
) -> anyhow::Result<zenoh::pubsub::Publisher<'a>> {
    session
        .declare_publisher(key.clone())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh publisher {key}: {e}"))
}

pub fn subscriber(
    session: &zenoh::Session,
    key: String,
) -> anyhow::Result<
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
> {
    session
        .declare_subscriber(key.clone())
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh subscriber {key}: {e}"))
}

/// Puts `bytes` on `publisher` (blocking while the link is congested).
pub fn put(publisher: &zenoh::pubsub::Publisher<'_>, bytes: Vec<u8>) -> anyhow::Result<()> {
    publisher
        .put(bytes)
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh put on {}: {e}", publisher.key_expr()))
}

/// Whether a subscriber anywhere matches `publisher` (a put without one goes nowhere).
pub fn matched(publisher: &zenoh::pubsub::Publisher<'_>) -> bool {
    publisher
        .matching_status()
        .wait()
        .is_ok_and(|s| s.matching())
}

/// This bridge's heartbeat, sent by a thread of its own every [`HEARTBEAT_EVERY`], so a
/// bridge blocked on a slow consumer still counts as there.
pub struct Beat {
    pub source: u32,
    bye: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Beat {
    /// Starts the heartbeat of `o`'s side of run `run_id`.
    pub fn start(session: &zenoh::Session, run_id: &str, o: &Options) -> anyhow::Result<Self> {
        let mut heartbeat = Heartbeat {
            host: o.host.clone(),
            side: o.side,
            source: source_id(&o.host),
            record_sizes: frame::record_sizes(),
            bye: false,
        };
        let source = heartbeat.source;
        let session = session.clone();
        let key = key(run_id, &format!("heartbeat/{}", o.side.name()));
        let bye = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let said = bye.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let publisher = match publisher(&session, key) {
                Ok(p) => {
                    let _ = ready_tx.send(Ok(()));
                    p
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            loop {
                heartbeat.bye = said.load(std::sync::atomic::Ordering::Relaxed);
                let sent = serde_json::to_vec(&heartbeat).map(|b| put(&publisher, b));
                if heartbeat.bye || !matches!(sent, Ok(Ok(()))) {
                    break;
                }
                std::thread::sleep(HEARTBEAT_EVERY);
            }
        });
        ready_rx
            .recv()
            .map_err(|_| anyhow::anyhow!("the heartbeat thread ended at once"))??;
        Ok(Self {
            source,
            bye,
            thread: Some(thread),
        })
    }

    /// Says goodbye (the peer stops waiting for this bridge) and stops the heartbeat.
    pub fn finish(mut self) {
        self.bye.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

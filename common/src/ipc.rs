//! The iceoryx2 services of a run and their message types. Every process opens every
//! service through [`Bus`], so all of them use the same builder values (iceoryx2 requires
//! it), and every service name starts with `ebe/<run id>/` (and the launch that started
//! the process, [`crate::cli::LaunchArgs`]), so two runs, or two launches of one run, never
//! meet.
//!
//! | service | pattern | payload | who |
//! |---|---|---|---|
//! | `transitions` | publish-subscribe, no loss | `[Transition]` slices | actors -> replay |
//! | `sample` | request-response | [`SampleRequest`] -> `[Transition]` batch | learner <-> replay |
//! | `episodes` | publish-subscribe, no loss | [`EpisodeMsg`] | actors -> learner |
//! | `weights` | publish-subscribe, history 1 | [`WeightsHeader`] + `[f32]` | learner -> actors |
//! | `control` | publish-subscribe, history 1 | [`ControlMsg`] | learner -> all |
//! | `snapshot` | request-response | [`SnapshotRequest`] -> [`SnapshotDone`] | learner <-> replay |
//! | `wake/<role>` | event | - | anyone -> the process of that role |
//!
//! No loss (`iceoryx2-notes.md`): safe overflow off, `RetryUntilDelivered`, and a send that
//! reached fewer subscribers than expected (the start-up race) is repeated. Waiting is on
//! the `wake/<role>` events with a timeout, never a busy loop.

use crate::cut::Cut;
pub use crate::cut::MAX_ACTORS;
use crate::transition::{Transition, MAX_TERMS};
pub use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// Transitions per published slice.
pub const SLICE: usize = 64;
/// Most transitions one sample response carries.
pub const MAX_BATCH: usize = 4096;

pub type Service = ipc::Service;
pub type Publisher<P, H = ()> = iceoryx2::port::publisher::Publisher<Service, P, H>;
pub type Subscriber<P, H = ()> = iceoryx2::port::subscriber::Subscriber<Service, P, H>;
pub type Listener = iceoryx2::port::listener::Listener<Service>;
pub type Notifier = iceoryx2::port::notifier::Notifier<Service>;
pub type SampleClient =
    iceoryx2::port::client::Client<Service, SampleRequest, (), [Transition], ()>;
pub type PendingSample =
    iceoryx2::pending_response::PendingResponse<Service, SampleRequest, (), [Transition], ()>;
pub type SampleServer =
    iceoryx2::port::server::Server<Service, SampleRequest, (), [Transition], ()>;
pub type SnapshotClient =
    iceoryx2::port::client::Client<Service, SnapshotRequest, (), SnapshotDone, ()>;
pub type SnapshotServer =
    iceoryx2::port::server::Server<Service, SnapshotRequest, (), SnapshotDone, ()>;

/// One finished episode, as an actor reports it (the learner's episode-end trigger).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
pub struct EpisodeMsg {
    pub actor: u32,
    /// How often this actor was restarted (its process generation); episodes count per
    /// generation.
    pub generation: u32,
    pub episode: u32,
    pub length: u32,
    pub heuristic_steps: u32,
    pub expert_steps: u32,
    pub success: bool,
    pub failure: bool,
    pub timeout: bool,
    pub _pad: [u8; 5],
    /// The weight version the episode was acted with.
    pub weight_version: u64,
    pub reward: f64,
    pub terms: [f64; MAX_TERMS],
    pub epsilon: f64,
    /// The closest grasp-centre to object distance and the best r_fingers (UR3 tasks).
    pub closest: f64,
    pub best_fingers: f64,
    /// When the actor sent it ([`monotonic_ns`]): the learner accounts episode ends of all
    /// actors in this order.
    pub sent_ns: u64,
}

/// CLOCK_MONOTONIC in nanoseconds: one clock for every process of a host, so send times
/// of different actors compare.
pub fn monotonic_ns() -> u64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given and nothing else.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

/// What comes with the weights: their version, the layout, and the learner's progress.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
pub struct WeightsHeader {
    pub version: u64,
    pub learner_steps: u64,
    /// Env steps of all episodes the learner has accounted.
    pub env_steps: u64,
    pub episodes: u64,
    /// Per policy (EBE-AC: pi_s, pi_z): layout hash and number of f32 in the payload.
    pub layout_hashes: [u64; 2],
    pub lengths: [u64; 2],
    pub policies: u32,
    pub _pad: u32,
    /// The episodes the learner has accounted (sync-mode actors wait on it; a resumed
    /// actor goes on from it).
    pub accounted: Cut,
}

/// A request for one uniformly sampled batch; served once the replay buffer has
/// inserted every episode of `after` (so an episode's transitions are in before the
/// updates it triggers).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
pub struct SampleRequest {
    pub batch: u32,
    pub _pad: u32,
    pub after: Cut,
}

/// The learner asks replay to save its buffer for checkpoint `checkpoint` (the learner's
/// episode count): the transitions of the episodes of `cut`, once all of them are in.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
pub struct SnapshotRequest {
    pub checkpoint: u64,
    pub cut: Cut,
}

/// Replay's answer: how many transitions it saved, or that saving failed (its log says
/// why).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
pub struct SnapshotDone {
    pub transitions: u64,
    pub saved: bool,
    pub _pad: [u8; 7],
}

/// Run-wide commands of the learner (the run's owner).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, ZeroCopySend)]
pub enum ControlMsg {
    /// The initial weights are out: actors may act.
    Start = 1,
    /// The run is over: every process finishes and exits.
    Shutdown = 2,
}

/// The processes of a run, each with its own wake-up event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Replay,
    Learner,
    Actors,
}

impl Role {
    fn name(self) -> &'static str {
        match self {
            Role::Replay => "replay",
            Role::Learner => "learner",
            Role::Actors => "actors",
        }
    }
}

/// An IPC failure, naming what failed.
#[derive(Debug, thiserror::Error)]
#[error("iceoryx2 {what}: {detail}")]
pub struct IpcError {
    pub what: String,
    pub detail: String,
}

fn err(what: impl Into<String>) -> impl FnOnce(&dyn std::fmt::Debug) -> IpcError {
    let what = what.into();
    move |e| IpcError {
        what,
        detail: format!("{e:?}"),
    }
}

macro_rules! ipc {
    ($e:expr, $what:expr) => {
        $e.map_err(|e| err($what)(&e))
    };
}

/// The longest launch identity ([`crate::cli::LaunchArgs::launch`]).
const MAX_LAUNCH: usize = 16;

/// The node of one process plus the run's service names.
pub struct Bus {
    pub node: Node<Service>,
    run_id: String,
    /// This process's launch (empty: a process started without one).
    launch: String,
    /// Set by SIGINT / SIGTERM (our own handler: iceoryx2's reported a termination
    /// request on the first check of a fresh process).
    terminate: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

/// Loads `configs/iceoryx2.toml` (by absolute path) as the process-wide iceoryx2 config and
/// quietens iceoryx2's logs to errors.
pub fn setup(config_file: &std::path::Path) -> Result<(), IpcError> {
    set_log_level(LogLevel::Error);
    let path = config_file.canonicalize().map_err(|e| IpcError {
        what: format!("config {}", config_file.display()),
        detail: e.to_string(),
    })?;
    let fp = ipc!(
        FilePath::new(path.display().to_string().as_bytes()),
        format!("config path {}", path.display())
    )?;
    ipc!(
        Config::setup_global_config_from_file(&fp),
        format!("config {}", path.display())
    )?;
    Ok(())
}

impl Bus {
    /// A node for one process of run `run_id` in launch `launch` (its launcher's identity,
    /// empty for none; call [`setup`] first).
    pub fn open(run_id: &str, launch: &str, process: &str) -> Result<Self, IpcError> {
        if launch.len() > MAX_LAUNCH || !launch.chars().all(|c| c.is_ascii_alphanumeric()) {
            return Err(IpcError {
                what: format!("--launch {launch:?}"),
                detail: format!("expected at most {MAX_LAUNCH} letters or digits"),
            });
        }
        let name = ipc!(NodeName::new(process), "node name")?;
        let node = ipc!(
            NodeBuilder::new()
                .name(&name)
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<Service>(),
            "node"
        )?;
        let terminate = ipc!(crate::signals::termination_flag(), "signal handler")?;
        Ok(Self {
            node,
            run_id: run_id.to_string(),
            launch: launch.to_string(),
            terminate,
        })
    }

    fn service_name(&self, service: &str) -> Result<ServiceName, IpcError> {
        ipc!(
            ServiceName::new(&match self.launch.as_str() {
                "" => format!("ebe/{}/{service}", self.run_id),
                launch => format!("ebe/{}/{launch}/{service}", self.run_id),
            }),
            "service name"
        )
    }

    /// Whether SIGINT / SIGTERM arrived.
    pub fn terminated(&self) -> bool {
        self.terminate.load(std::sync::atomic::Ordering::Relaxed)
    }

    fn transitions(
        &self,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Service, [Transition], ()>,
        IpcError,
    > {
        ipc!(
            self.node
                .service_builder(&self.service_name("transitions")?)
                .publish_subscribe::<[Transition]>()
                .enable_safe_overflow(false)
                .history_size(0)
                .subscriber_max_buffer_size(64)
                .subscriber_max_borrowed_samples(4)
                .max_publishers(MAX_ACTORS + 2)
                .max_subscribers(2)
                .max_nodes(MAX_ACTORS + 8)
                .open_or_create(),
            "service transitions"
        )
    }

    pub fn transitions_publisher(&self) -> Result<Publisher<[Transition]>, IpcError> {
        ipc!(
            self.transitions()?
                .publisher_builder()
                .initial_max_slice_len(SLICE)
                .max_loaned_samples(2)
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                .create(),
            "publisher transitions"
        )
    }

    pub fn transitions_subscriber(&self) -> Result<Subscriber<[Transition]>, IpcError> {
        ipc!(
            self.transitions()?
                .subscriber_builder()
                .buffer_size(64)
                .create(),
            "subscriber transitions"
        )
    }

    fn episodes(
        &self,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Service, EpisodeMsg, ()>,
        IpcError,
    > {
        ipc!(
            self.node
                .service_builder(&self.service_name("episodes")?)
                .publish_subscribe::<EpisodeMsg>()
                .enable_safe_overflow(false)
                .history_size(0)
                .subscriber_max_buffer_size(256)
                .subscriber_max_borrowed_samples(4)
                .max_publishers(MAX_ACTORS + 2)
                .max_subscribers(2)
                .max_nodes(MAX_ACTORS + 8)
                .open_or_create(),
            "service episodes"
        )
    }

    pub fn episodes_publisher(&self) -> Result<Publisher<EpisodeMsg>, IpcError> {
        ipc!(
            self.episodes()?
                .publisher_builder()
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                .create(),
            "publisher episodes"
        )
    }

    pub fn episodes_subscriber(&self) -> Result<Subscriber<EpisodeMsg>, IpcError> {
        ipc!(
            self.episodes()?
                .subscriber_builder()
                .buffer_size(256)
                .create(),
            "subscriber episodes"
        )
    }

    fn weights(
        &self,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<
            Service,
            [f32],
            WeightsHeader,
        >,
        IpcError,
    > {
        ipc!(
            self.node
                .service_builder(&self.service_name("weights")?)
                .publish_subscribe::<[f32]>()
                .user_header::<WeightsHeader>()
                .enable_safe_overflow(true)
                .history_size(1)
                .subscriber_max_buffer_size(2)
                .subscriber_max_borrowed_samples(2)
                .max_publishers(1)
                .max_subscribers(MAX_ACTORS + 2)
                .max_nodes(MAX_ACTORS + 8)
                .open_or_create(),
            "service weights"
        )
    }

    /// The weights publisher; `max_len` is the most f32 one message carries.
    pub fn weights_publisher(
        &self,
        max_len: usize,
    ) -> Result<Publisher<[f32], WeightsHeader>, IpcError> {
        ipc!(
            self.weights()?
                .publisher_builder()
                .initial_max_slice_len(max_len)
                .max_loaned_samples(1)
                .create(),
            "publisher weights"
        )
    }

    pub fn weights_subscriber(&self) -> Result<Subscriber<[f32], WeightsHeader>, IpcError> {
        ipc!(
            self.weights()?.subscriber_builder().buffer_size(2).create(),
            "subscriber weights"
        )
    }

    fn control(
        &self,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Service, ControlMsg, ()>,
        IpcError,
    > {
        ipc!(
            self.node
                .service_builder(&self.service_name("control")?)
                .publish_subscribe::<ControlMsg>()
                .enable_safe_overflow(true)
                .history_size(1)
                .subscriber_max_buffer_size(4)
                .subscriber_max_borrowed_samples(2)
                .max_publishers(2)
                .max_subscribers(MAX_ACTORS + 4)
                .max_nodes(MAX_ACTORS + 8)
                .open_or_create(),
            "service control"
        )
    }

    pub fn control_publisher(&self) -> Result<Publisher<ControlMsg>, IpcError> {
        ipc!(
            self.control()?.publisher_builder().create(),
            "publisher control"
        )
    }

    pub fn control_subscriber(&self) -> Result<Subscriber<ControlMsg>, IpcError> {
        ipc!(
            self.control()?.subscriber_builder().buffer_size(4).create(),
            "subscriber control"
        )
    }

    fn sample(
        &self,
    ) -> Result<
        iceoryx2::service::port_factory::request_response::PortFactory<
            Service,
            SampleRequest,
            (),
            [Transition],
            (),
        >,
        IpcError,
    > {
        ipc!(
            self.node
                .service_builder(&self.service_name("sample")?)
                .request_response::<SampleRequest, [Transition]>()
                .enable_safe_overflow_for_requests(false)
                .enable_safe_overflow_for_responses(false)
                .max_active_requests_per_client(2)
                .max_response_buffer_size(2)
                .max_servers(1)
                .max_clients(2)
                .max_nodes(MAX_ACTORS + 8)
                .open_or_create(),
            "service sample"
        )
    }

    pub fn sample_server(&self, max_batch: usize) -> Result<SampleServer, IpcError> {
        ipc!(
            self.sample()?
                .server_builder()
                .initial_max_slice_len(max_batch)
                .create(),
            "server sample"
        )
    }

    pub fn sample_client(&self) -> Result<SampleClient, IpcError> {
        ipc!(self.sample()?.client_builder().create(), "client sample")
    }

    fn snapshot(
        &self,
    ) -> Result<
        iceoryx2::service::port_factory::request_response::PortFactory<
            Service,
            SnapshotRequest,
            (),
            SnapshotDone,
            (),
        >,
        IpcError,
    > {
        ipc!(
            self.node
                .service_builder(&self.service_name("snapshot")?)
                .request_response::<SnapshotRequest, SnapshotDone>()
                .enable_safe_overflow_for_requests(false)
                .enable_safe_overflow_for_responses(false)
                .max_active_requests_per_client(1)
                .max_response_buffer_size(1)
                .max_servers(1)
                .max_clients(1)
                .max_nodes(MAX_ACTORS + 8)
                .open_or_create(),
            "service snapshot"
        )
    }

    pub fn snapshot_server(&self) -> Result<SnapshotServer, IpcError> {
        ipc!(
            self.snapshot()?.server_builder().create(),
            "server snapshot"
        )
    }

    pub fn snapshot_client(&self) -> Result<SnapshotClient, IpcError> {
        ipc!(
            self.snapshot()?.client_builder().create(),
            "client snapshot"
        )
    }

    fn event(
        &self,
        role: Role,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Service>, IpcError> {
        ipc!(
            self.node
                .service_builder(&self.service_name(&format!("wake/{}", role.name()))?)
                .event()
                .max_listeners(MAX_ACTORS + 2)
                .max_notifiers(MAX_ACTORS + 4)
                .max_nodes(MAX_ACTORS + 8)
                .open_or_create(),
            "service wake"
        )
    }

    /// A notifier that wakes the process(es) of `role`.
    pub fn notifier(&self, role: Role) -> Result<Notifier, IpcError> {
        ipc!(self.event(role)?.notifier_builder().create(), "notifier")
    }

    /// The wake-up listener of this process's `role`.
    pub fn listener(&self, role: Role) -> Result<Listener, IpcError> {
        ipc!(self.event(role)?.listener_builder().create(), "listener")
    }
}

/// Blocks until woken (or `timeout`), then drains pending wake-ups.
pub fn wait(listener: &Listener, timeout: Duration) {
    let _ = listener.timed_wait(|_| {}, timeout);
    let _ = listener.try_wait(|_| {});
}

/// Whether a repeated send got through.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sent {
    Delivered,
    /// `stop` said the run is over before the send reached its subscribers.
    Stopped,
}

/// Repeats `send` (which returns how many subscribers it reached) until it reached
/// `receivers` (the start-up race drops a send into a full buffer before the subscriber's
/// first receive), or until `stop()` says the run is over; fails after `deadline`.
fn send_until_delivered(
    what: &str,
    mut send: impl FnMut() -> Result<usize, IpcError>,
    update_connections: impl Fn(),
    receivers: usize,
    deadline: Duration,
    stop: &dyn Fn() -> bool,
) -> Result<Sent, IpcError> {
    let start = Instant::now();
    loop {
        let reached = send()?;
        if reached >= receivers {
            return Ok(Sent::Delivered);
        }
        if stop() {
            return Ok(Sent::Stopped);
        }
        if start.elapsed() > deadline {
            return Err(IpcError {
                what: what.into(),
                detail: format!("reached {reached} of {receivers} subscribers within {deadline:?}"),
            });
        }
        update_connections();
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Publishes `items` as one slice until it reached `receivers` subscribers (see
/// [`send_until_delivered`]).
pub fn publish_slice(
    publisher: &Publisher<[Transition]>,
    items: &[Transition],
    receivers: usize,
    deadline: Duration,
    stop: &dyn Fn() -> bool,
) -> Result<Sent, IpcError> {
    let send = || {
        let sample = ipc!(publisher.loan_slice_uninit(items.len()), "loan transitions")?;
        ipc!(sample.write_from_slice(items).send(), "send transitions")
    };
    let update = || {
        let _ = publisher.update_connections();
    };
    send_until_delivered("send transitions", send, update, receivers, deadline, stop)
}

/// Sends one value until it reached `receivers` subscribers (see [`send_until_delivered`]).
pub fn publish_copy<T: Copy + std::fmt::Debug + ZeroCopySend>(
    publisher: &Publisher<T>,
    value: T,
    receivers: usize,
    deadline: Duration,
    stop: &dyn Fn() -> bool,
) -> Result<Sent, IpcError> {
    let send = || ipc!(publisher.send_copy(value), "send");
    let update = || {
        let _ = publisher.update_connections();
    };
    send_until_delivered("send", send, update, receivers, deadline, stop)
}

/// Removes the shared-memory resources of dead processes (e.g. after `kill -9`); returns
/// how many dead nodes were cleaned.
pub fn cleanup_stale(bus: &Bus) -> u64 {
    bus.node.try_cleanup_dead_nodes().cleanups
}

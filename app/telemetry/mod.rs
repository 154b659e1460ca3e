//! Rerun (DESIGN §5): the drive loop's [`sink::Telemetry`], the dataset viewer ([`view`]), the
//! blueprint, and where the data goes — a spawned viewer, a running one (gRPC), an `.rrd` file,
//! or several at once.
//!
//! One recording per episode (application id `pitlane`, recording id `NAME/episode_K`), on the
//! timelines `step` (sequence) and `sim_time` (seconds). All recordings of a run share one
//! connection and one file, so a `.rrd` holds every episode. A viewer that goes away never
//! stops or slows driving: its sink drops what it cannot send, and the run says so once.

pub mod blueprint;
pub mod paths;
pub mod scene;
pub mod sink;
pub mod view;

use anyhow::{Context, bail};
use re_sdk::sink::{FileSink, GrpcSink, LogSink, SinkFlushError};
use re_sdk::{RecordingStream, RecordingStreamBuilder};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

pub const APPLICATION_ID: &str = "pitlane";

/// Where Rerun data goes (`--rerun spawn`, `--rerun connect[=URL]`, `--rerun save=FILE`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RerunTarget {
    /// Start a viewer (`rerun` on PATH) and stream to it.
    Spawn,
    /// Stream to a running viewer over gRPC.
    Connect(String),
    /// Write an `.rrd` file.
    Save(PathBuf),
}

impl std::str::FromStr for RerunTarget {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.split_once('=') {
            None if s == "spawn" => Ok(RerunTarget::Spawn),
            None if s == "connect" => Ok(RerunTarget::Connect(re_sdk::DEFAULT_CONNECT_URL.to_string())),
            Some(("connect", url)) if !url.is_empty() => Ok(RerunTarget::Connect(url.to_string())),
            Some(("save", file)) if !file.is_empty() => Ok(RerunTarget::Save(PathBuf::from(file))),
            _ => Err(format!("{s:?} is not spawn, connect, connect=URL (e.g. {}) or save=FILE.rrd", re_sdk::DEFAULT_CONNECT_URL)),
        }
    }
}

/// A sink shared by the recordings of a run (one file, one viewer queue).
struct Shared<S: LogSink>(Arc<S>);

impl<S: LogSink> LogSink for Shared<S> {
    fn send(&self, msg: re_sdk::log::LogMsg) {
        self.0.send(msg);
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), SinkFlushError> {
        self.0.flush_blocking(timeout)
    }

    fn default_batcher_config(&self) -> re_sdk::log::ChunkBatcherConfig {
        self.0.default_batcher_config()
    }

    fn defers_finalization_to_shutdown(&self) -> bool {
        self.0.defers_finalization_to_shutdown()
    }
}

/// Messages waiting for the live viewer; beyond this they are dropped (a few seconds of driving).
const LIVE_QUEUE: usize = 4096;

/// The live viewer's side of the run. gRPC sends block when the viewer is gone or slow, so they
/// happen on a thread of their own behind a bounded queue; the drive loop only ever `try_send`s.
struct Forwarder {
    queue: std::sync::mpsc::SyncSender<re_sdk::log::LogMsg>,
    dropped: std::sync::atomic::AtomicU64,
}

impl LogSink for Forwarder {
    fn send(&self, msg: re_sdk::log::LogMsg) {
        if self.queue.try_send(msg).is_err() {
            self.dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
    }

    fn flush_blocking(&self, _timeout: Duration) -> Result<(), SinkFlushError> {
        // Never wait for a viewer: the end of an episode must not stall on it.
        Ok(())
    }

    fn default_batcher_config(&self) -> re_sdk::log::ChunkBatcherConfig {
        re_sdk::log::ChunkBatcherConfig::LOW_LATENCY
    }
}

struct Live {
    sink: Arc<GrpcSink>,
    forwarder: Arc<Forwarder>,
    /// Signals when the forwarding thread has sent everything queued.
    drained: std::sync::mpsc::Receiver<()>,
    url: String,
    since: Instant,
    warned: bool,
}

/// The open destinations of a run.
pub struct Streams {
    file: Option<(Arc<FileSink>, PathBuf)>,
    live: Option<Live>,
}

impl Streams {
    pub fn open(targets: &[RerunTarget]) -> anyhow::Result<Streams> {
        let mut streams = Streams { file: None, live: None };
        for target in targets {
            match target {
                RerunTarget::Save(path) => {
                    if streams.file.is_some() {
                        bail!("--rerun save=… was given twice; one .rrd file per run");
                    }
                    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
                    }
                    let sink = FileSink::new(path.clone()).with_context(|| format!("cannot write the Rerun file {}", path.display()))?;
                    streams.file = Some((Arc::new(sink), path.clone()));
                }
                RerunTarget::Connect(url) => streams.connect(url)?,
                RerunTarget::Spawn => {
                    let opts = re_sdk::SpawnOptions::default();
                    re_sdk::spawn(&opts).map_err(|err| match err {
                        re_sdk::SpawnError::ExecutableNotFound { .. } | re_sdk::SpawnError::ExecutableNotFoundInPath { .. } => anyhow::anyhow!(
                            "--rerun spawn: no `rerun` viewer on PATH; install the matching one with `pip install rerun-sdk==0.36.3`, or use --rerun save=FILE.rrd"
                        ),
                        other => anyhow::anyhow!("--rerun spawn: {other}"),
                    })?;
                    streams.connect(&format!("rerun+http://{}/proxy", opts.connect_addr()))?;
                }
            }
        }
        Ok(streams)
    }

    fn connect(&mut self, url: &str) -> anyhow::Result<()> {
        if self.live.is_some() {
            bail!("one live viewer per run: give --rerun spawn or --rerun connect once");
        }
        let uri = url.parse().map_err(|err| anyhow::anyhow!("--rerun connect={url}: not a Rerun URL ({err}); e.g. {}", re_sdk::DEFAULT_CONNECT_URL))?;
        let sink = Arc::new(GrpcSink::new(uri));
        let (queue, pending) = std::sync::mpsc::sync_channel(LIVE_QUEUE);
        let (done, drained) = std::sync::mpsc::channel();
        let grpc = sink.clone();
        std::thread::Builder::new()
            .name("rerun-live".into())
            .spawn(move || {
                for msg in pending {
                    grpc.send(msg);
                }
                done.send(()).ok();
            })
            .context("cannot start the thread that feeds the viewer")?;
        let forwarder = Arc::new(Forwarder { queue, dropped: std::sync::atomic::AtomicU64::new(0) });
        self.live = Some(Live { sink, forwarder, drained, url: url.to_string(), since: Instant::now(), warned: false });
        Ok(())
    }

    pub fn is_empty(&self) -> bool {
        self.file.is_none() && self.live.is_none()
    }

    /// A new recording on every destination, with the blueprint sent (`policy`: a policy
    /// drives it, so the layout puts its probabilities first).
    pub fn recording(&self, recording_id: &str, name: &str, policy: bool) -> anyhow::Result<RecordingStream> {
        let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
        if let Some((file, _)) = &self.file {
            sinks.push(Box::new(Shared(file.clone())));
        }
        if let Some(live) = &self.live {
            sinks.push(Box::new(Shared(live.forwarder.clone())));
        }
        let rec = RecordingStreamBuilder::new(APPLICATION_ID)
            .recording_id(recording_id)
            .recording_name(name)
            .set_sinks(sinks)
            .context("cannot start a Rerun recording")?;
        blueprint::blueprint(policy).send(&rec, re_sdk::blueprint::BlueprintActivation { make_active: true, make_default: true })?;
        Ok(rec)
    }

    /// Says once that the live viewer is unreachable; driving goes on regardless.
    pub fn check_viewer(&mut self) {
        use re_sdk::sink::GrpcSinkConnectionState as State;
        let Some(live) = self.live.as_mut() else { return };
        if live.warned {
            return;
        }
        let gone = match live.sink.status() {
            State::Connected => live.forwarder.dropped.load(std::sync::atomic::Ordering::Relaxed) > 0,
            State::Connecting { .. } => live.since.elapsed() > Duration::from_secs(3),
            State::Disconnected(_) => true,
        };
        if gone {
            live.warned = true;
            eprintln!(
                "rerun: no viewer answers at {} — driving goes on without it{}",
                live.url,
                if self.file.is_some() { " (the .rrd file is still written)" } else { "" }
            );
        }
    }

    /// Flushes what can be flushed: the file fully, a live viewer for at most two seconds.
    pub fn finish(mut self) -> anyhow::Result<Option<PathBuf>> {
        self.check_viewer();
        if let Some(live) = self.live.take() {
            // Hand over what is queued if the viewer is there; a gone viewer is not waited for
            // (its thread ends with the process).
            let connected = matches!(live.sink.status(), re_sdk::sink::GrpcSinkConnectionState::Connected);
            drop(live.forwarder);
            let drained = connected && live.drained.recv_timeout(Duration::from_secs(5)).is_ok();
            let flushed = drained && live.sink.flush_blocking(Duration::from_secs(2)).is_ok();
            if !flushed && !live.warned {
                eprintln!("rerun: the viewer at {} did not take all data before the end", live.url);
            }
        }
        let path = match self.file.take() {
            Some((file, path)) => {
                file.flush_blocking(Duration::from_secs(30)).map_err(|err| anyhow::anyhow!("writing {} failed: {err}", path.display()))?;
                // The footer is written when the last reference goes.
                drop(file);
                Some(path)
            }
            None => None,
        };
        Ok(path)
    }
}

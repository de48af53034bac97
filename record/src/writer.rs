//! The IO half of a recording: one thread that converts each event once and
//! hands the messages to the MCAP file and the live view ([`crate::live`]),
//! fed through a bounded queue the Zenoh sim's lockstep path never waits on.
//!
//! Chunks are closed every [`FLUSH_TICKS`] ticks (and at 1 MiB), each one
//! written whole before the next begins, so a file whose writer was killed
//! reads up to its last closed chunk (docs/architecture.md#recording).

use crate::convert::{Converter, Event, Message, Topic};
use crate::live::LiveView;
use crate::run_info::{RunInfo, METADATA};
use hhma_agents::mission::EpisodeResult;
use hhma_agents::tap::{FrameFate, Tap};
use hhma_sim::world::{Sensing, Snapshot};
use mcap::records::MessageHeader;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Ticks per chunk: a killed run loses at most this many ticks of its
/// recording. 10 keeps chunks of a few kB to tens of kB, which still
/// compress well.
pub const FLUSH_TICKS: u64 = 10;

/// Batches the queue holds before the tap starts dropping: a batch is a tick
/// (or [`BATCH`] events), so this is several hundred ticks of slack.
pub const QUEUE: usize = 512;

/// Events a tap gathers before it hands them over when no tick closes the
/// batch first (`hhma record` sees only the wire, never a tick). One send per
/// tick instead of one per event: a send wakes the writer thread, and that
/// wake-up cost more than the conversion did.
pub const BATCH: usize = 64;

/// A recording that could not be made, naming its file when it has one.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot create the recording {file}: {source}")]
    Create {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("writing the recording {file}: {message}")]
    Write { file: PathBuf, message: String },
    #[error("starting the recording thread: {0}")]
    Thread(std::io::Error),
    #[error("the recording thread panicked")]
    Panicked,
}

/// What a recording wrote, and what it lost.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecordStats {
    /// Messages written to the file.
    pub messages: u64,
    /// Events the tap dropped because the writer's queue was full.
    pub dropped: u64,
    /// Messages whose write failed (the first error ends the recording).
    pub failed: u64,
    /// The file's size (bytes).
    pub bytes: u64,
}

/// A recording's outputs fed by one conversion thread, and the tap that
/// feeds it: [`Recorder::tap`] copies what the ocean shows into the queue, the
/// thread converts each event once and hands the messages to the MCAP file
/// and the live view, whichever it has.
pub struct Recorder {
    file: Option<PathBuf>,
    tx: SyncSender<Vec<Event>>,
    dropped: Arc<AtomicU64>,
    thread: JoinHandle<Outputs>,
}

/// What [`Recorder::finish`] hands back.
pub struct Finished {
    /// What the MCAP file holds (when there was one).
    pub file: Option<RecordStats>,
    /// The live view, still serving: its owner decides how long it lingers.
    pub live: Option<LiveView>,
    /// Events the tap dropped because the queue was full (both outputs miss them).
    pub dropped: u64,
}

/// What the conversion thread writes to and gives back at the end.
struct Outputs {
    file: Option<McapFile>,
    live: Option<LiveView>,
}

impl Recorder {
    /// Creates `file` (replacing it), writes what the run is made of
    /// (`info`, the `hhma` metadata record) and starts its writer thread, so
    /// an unwritable path fails here, before any episode runs.
    ///
    /// # Errors
    /// The file cannot be created or its header written.
    pub fn create(file: &Path, info: &RunInfo) -> Result<Recorder, RecordError> {
        Recorder::start(info, Some(file), None)
    }

    /// Starts the conversion thread for the MCAP `file` (created here,
    /// replacing it) and the `live` view, either or both.
    ///
    /// # Errors
    /// The file cannot be created or its header written, or the thread not
    /// started.
    pub fn start(
        info: &RunInfo,
        file: Option<&Path>,
        live: Option<LiveView>,
    ) -> Result<Recorder, RecordError> {
        let mcap = file.map(|f| McapFile::create(f, info)).transpose()?;
        let (tx, rx) = mpsc::sync_channel(QUEUE);
        let conv = Converter::new(&info.scenario);
        let out = Outputs { file: mcap, live };
        let thread = std::thread::Builder::new()
            .name("hhma-record".into())
            .spawn(move || convert(conv, rx, out))
            .map_err(RecordError::Thread)?;
        Ok(Recorder {
            file: file.map(Path::to_path_buf),
            tx,
            dropped: Arc::new(AtomicU64::new(0)),
            thread,
        })
    }

    /// A tap for one episode's ocean (the recording holds one episode).
    pub fn tap(&self, full: WhenFull) -> Box<dyn Tap> {
        Box::new(QueueTap {
            tx: self.tx.clone(),
            dropped: self.dropped.clone(),
            full,
            batch: Vec::with_capacity(BATCH),
        })
    }

    /// Waits for the thread to drain the queue and close the file (call once
    /// the tap is finished or dropped); the live view comes back serving.
    ///
    /// # Errors
    /// A write failed: the error names the file and counts what was lost.
    pub fn finish(self) -> Result<Finished, RecordError> {
        let Recorder {
            file,
            tx,
            dropped,
            thread,
        } = self;
        drop(tx);
        let dropped = dropped.load(Ordering::Relaxed);
        let out = thread.join().map_err(|_| RecordError::Panicked)?;
        let stats = match (out.file, file) {
            (Some(mcap), Some(file)) => match mcap.close() {
                Ok(messages) => Some(RecordStats {
                    messages,
                    dropped,
                    failed: 0,
                    bytes: std::fs::metadata(&file).map_or(0, |m| m.len()),
                }),
                Err((failed, why)) => {
                    if let Some(live) = out.live {
                        live.close();
                    }
                    return Err(RecordError::Write {
                        file,
                        message: format!(
                            "{why} ({failed} messages not written, {dropped} dropped)"
                        ),
                    });
                }
            },
            _ => None,
        };
        Ok(Finished {
            file: stats,
            live: out.live,
            dropped,
        })
    }
}

/// What a tap does when the writer's queue is full.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WhenFull {
    /// Drop the event and count it: the Zenoh sim, whose lockstep path other
    /// processes wait on, never waits on the disk.
    Drop,
    /// Wait for room: the in-process loop, which nobody else waits on, runs
    /// at the writer's pace and records everything.
    Wait,
}

/// The mission loop's end: copies what it is shown into owned [`Event`]s and
/// hands them to the queue a batch at a time, counting what does not get in.
struct QueueTap {
    tx: SyncSender<Vec<Event>>,
    dropped: Arc<AtomicU64>,
    full: WhenFull,
    batch: Vec<Event>,
}

impl QueueTap {
    /// Adds `event` to the batch; a tick, the episode's end or a full batch
    /// hands it over.
    fn push(&mut self, event: Event) {
        let closes = matches!(event, Event::Tick { .. } | Event::Finished(_));
        self.batch.push(event);
        if closes || self.batch.len() >= BATCH {
            self.flush();
        }
    }

    fn flush(&mut self) {
        if self.batch.is_empty() {
            return;
        }
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        let n = batch.len() as u64;
        let sent = match self.full {
            WhenFull::Drop => self.tx.try_send(batch).is_ok(),
            WhenFull::Wait => self.tx.send(batch).is_ok(),
        };
        if !sent {
            self.dropped.fetch_add(n, Ordering::Relaxed);
        }
    }
}

/// A tap dropped before its episode finished (a stopped recorder, a killed
/// run) still hands over what it gathered.
impl Drop for QueueTap {
    fn drop(&mut self) {
        self.flush();
    }
}

impl Tap for QueueTap {
    fn sensed(&mut self, snapshot: &Snapshot, sensing: &Sensing) {
        self.push(Event::Tick {
            snapshot: snapshot.clone(),
            uav_heading: sensing.uav.heading,
            sonar: sensing.uuvs.iter().map(|u| u.kappa).collect(),
        });
    }

    fn frame(&mut self, f: &FrameFate<'_>) {
        self.push(Event::Frame {
            link: f.link,
            src: f.src,
            dst: f.dst,
            sent: f.sent,
            bytes: f.bytes,
            msg: f.msg.clone(),
            outcome: f.outcome,
        });
    }

    fn wire(&mut self, time: f64, key: &str, payload: &[u8], attachment: &[u8]) {
        self.push(Event::Wire {
            time,
            key: key.to_string(),
            payload: payload.to_vec(),
            attachment: attachment.to_vec(),
        });
    }

    fn finished(&mut self, result: &EpisodeResult) {
        let mut result = result.clone();
        // The trace and the plots' extras are the recording itself.
        result.trace = Vec::new();
        result.detections = Vec::new();
        result.estimates = Vec::new();
        self.push(Event::Finished(Box::new(result)));
    }
}

/// The conversion thread: converts each event once and hands its messages
/// to every output, until the queue closes.
fn convert(mut conv: Converter, rx: Receiver<Vec<Event>>, mut outputs: Outputs) -> Outputs {
    let mut out: Vec<Message> = Vec::new();
    for event in rx.into_iter().flatten() {
        let tick = matches!(event, Event::Tick { .. });
        conv.convert(event, &mut out);
        if let Some(f) = &mut outputs.file {
            f.write(&out, tick);
        }
        if let Some(l) = &mut outputs.live {
            l.log(&out);
        }
        out.clear();
    }
    if let Some(l) = &mut outputs.live {
        l.end();
    }
    outputs
}

/// An MCAP file open for writing: it closes a chunk every [`FLUSH_TICKS`]
/// ticks and, after its first failed write, only counts what it loses.
struct McapFile {
    w: mcap::Writer<BufWriter<File>>,
    channels: HashMap<Topic, (u16, u32)>,
    schemas: HashMap<String, u16>,
    written: u64,
    ticks: u64,
    /// Messages lost since the first error, and that error.
    failure: Option<(u64, String)>,
}

impl McapFile {
    /// Creates `file` with the header and the run's metadata (`info`).
    fn create(file: &Path, info: &RunInfo) -> Result<McapFile, RecordError> {
        let failed = |e: mcap::McapError| RecordError::Write {
            file: file.into(),
            message: e.to_string(),
        };
        let out = File::create(file).map_err(|source| RecordError::Create {
            file: file.into(),
            source,
        })?;
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(1 << 20))
            .profile("")
            .library(format!("hhma-record {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(out))
            .map_err(failed)?;
        w.write_metadata(&mcap::records::Metadata {
            name: METADATA.into(),
            metadata: info.to_metadata(),
        })
        .map_err(failed)?;
        Ok(McapFile {
            w,
            channels: HashMap::new(),
            schemas: HashMap::new(),
            written: 0,
            ticks: 0,
            failure: None,
        })
    }

    /// Writes one event's messages; `tick` when the event was a tick.
    fn write(&mut self, out: &[Message], tick: bool) {
        let mut rest = out.iter();
        if self.failure.is_none() {
            for m in rest.by_ref() {
                match self.put(m) {
                    Ok(()) => self.written += 1,
                    Err(e) => {
                        self.failure = Some((1, e.to_string()));
                        break;
                    }
                }
            }
        }
        if let Some((failed, _)) = &mut self.failure {
            *failed += rest.len() as u64;
            return;
        }
        if tick {
            self.ticks += 1;
            if self.ticks.is_multiple_of(FLUSH_TICKS) {
                if let Err(e) = self.w.flush() {
                    self.failure = Some((0, e.to_string()));
                }
            }
        }
    }

    /// Closes the file: the messages written, or those lost and why.
    fn close(mut self) -> Result<u64, (u64, String)> {
        if self.failure.is_none() {
            if let Err(e) = self.w.finish() {
                self.failure = Some((0, e.to_string()));
            }
        }
        match self.failure {
            None => Ok(self.written),
            Some(f) => Err(f),
        }
    }

    /// Writes one message, adding its schema and channel the first time.
    fn put(&mut self, m: &Message) -> mcap::McapResult<()> {
        let (channel, seq) = match self.channels.get_mut(&m.topic) {
            Some(c) => c,
            None => {
                let (schema, encoding) = (m.describe)();
                let schema_id = match schema {
                    None => 0,
                    Some(s) => match self.schemas.get(&s.name) {
                        Some(&id) => id,
                        None => {
                            let id = self.w.add_schema(&s.name, &s.encoding, &s.data)?;
                            self.schemas.insert(s.name.clone(), id);
                            id
                        }
                    },
                };
                let id = self
                    .w
                    .add_channel(schema_id, &m.topic, &encoding, &BTreeMap::new())?;
                self.channels.entry(m.topic.clone()).or_insert((id, 0))
            }
        };
        *seq += 1;
        self.w.write_to_known_channel(
            &MessageHeader {
                channel_id: *channel,
                sequence: *seq,
                log_time: m.time,
                publish_time: m.time,
            },
            &m.data,
        )
    }
}

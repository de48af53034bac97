//! The IO half of a recording: one thread per file that converts and writes,
//! fed through a bounded queue the mission loop never waits on.
//!
//! Chunks are closed every [`FLUSH_TICKS`] ticks (and at 1 MiB), each one
//! written whole before the next begins, so a file whose writer was killed
//! reads up to its last closed chunk (docs/architecture.md#recording).

use crate::convert::{Converter, Event, Message};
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
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Ticks per chunk: a killed run loses at most this many ticks of its
/// recording. 10 keeps chunks of a few kB to tens of kB, which still
/// compress well.
pub const FLUSH_TICKS: u64 = 10;

/// Events the queue holds before the tap starts dropping (about 20 per tick
/// of the paper scenario: several hundred ticks of slack).
pub const QUEUE: usize = 16_384;

/// A recording that could not be made, naming its file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot create the recording {file}: {source}")]
    Create {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("writing the recording {file}: {message}")]
    Write { file: PathBuf, message: String },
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

/// An MCAP file being written by its own thread; [`Recorder::tap`] feeds it.
pub struct Recorder {
    file: PathBuf,
    tx: SyncSender<Event>,
    dropped: Arc<AtomicU64>,
    thread: JoinHandle<Result<u64, (u64, String)>>,
}

impl Recorder {
    /// Creates `file` (replacing it), writes what the run is made of
    /// (`info`, the `hhma` metadata record) and starts its writer thread, so
    /// an unwritable path fails here, before any episode runs.
    ///
    /// # Errors
    /// The file cannot be created or its header written.
    pub fn create(file: &Path, info: &RunInfo) -> Result<Recorder, RecordError> {
        let create = |source| RecordError::Create {
            file: file.into(),
            source,
        };
        let out = File::create(file).map_err(create)?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(1 << 20))
            .profile("")
            .library(format!("hhma-record {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(out))
            .map_err(|e| RecordError::Write {
                file: file.into(),
                message: e.to_string(),
            })?;
        let header = mcap::records::Metadata {
            name: METADATA.into(),
            metadata: info.to_metadata(),
        };
        writer
            .write_metadata(&header)
            .map_err(|e| RecordError::Write {
                file: file.into(),
                message: e.to_string(),
            })?;
        let (tx, rx) = mpsc::sync_channel(QUEUE);
        let conv = Converter::new(&info.scenario);
        let thread = std::thread::Builder::new()
            .name("hhma-record".into())
            .spawn(move || write(writer, conv, rx))
            .map_err(create)?;
        Ok(Recorder {
            file: file.into(),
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
        })
    }

    /// Waits for the writer to drain the queue and close the file (call once
    /// the tap is finished or dropped).
    ///
    /// # Errors
    /// A write failed: the error names the file and counts what was lost.
    pub fn finish(self) -> Result<RecordStats, RecordError> {
        let Recorder {
            file,
            tx,
            dropped,
            thread,
        } = self;
        drop(tx);
        let joined = thread
            .join()
            .unwrap_or(Err((0, "the writer thread panicked".into())));
        let bytes = std::fs::metadata(&file).map_or(0, |m| m.len());
        let dropped = dropped.load(Ordering::Relaxed);
        match joined {
            Ok(messages) => Ok(RecordStats {
                messages,
                dropped,
                failed: 0,
                bytes,
            }),
            Err((failed, why)) => Err(RecordError::Write {
                file,
                message: format!("{why} ({failed} messages not written, {dropped} dropped)"),
            }),
        }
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
/// hands them to the queue, counting what does not get in.
struct QueueTap {
    tx: SyncSender<Event>,
    dropped: Arc<AtomicU64>,
    full: WhenFull,
}

impl QueueTap {
    fn send(&self, event: Event) {
        let sent = match self.full {
            WhenFull::Drop => match self.tx.try_send(event) {
                Ok(()) => true,
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => false,
            },
            WhenFull::Wait => self.tx.send(event).is_ok(),
        };
        if !sent {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl Tap for QueueTap {
    fn sensed(&mut self, snapshot: &Snapshot, sensing: &Sensing) {
        self.send(Event::Tick {
            snapshot: snapshot.clone(),
            sonar: sensing.uuvs.iter().map(|u| u.kappa).collect(),
        });
    }

    fn frame(&mut self, f: &FrameFate<'_>) {
        self.send(Event::Frame {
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
        self.send(Event::Wire {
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
        self.send(Event::Finished(Box::new(result)));
    }
}

/// The writer thread: converts each event, writes its messages, closes a
/// chunk every [`FLUSH_TICKS`] ticks and the file when the queue closes.
/// Returns the messages written, or those that failed and why.
fn write(
    mut w: mcap::Writer<BufWriter<File>>,
    mut conv: Converter,
    rx: Receiver<Event>,
) -> Result<u64, (u64, String)> {
    let mut channels: HashMap<String, (u16, u32)> = HashMap::new();
    let mut schemas: HashMap<String, u16> = HashMap::new();
    let mut out: Vec<Message> = Vec::new();
    let (mut written, mut ticks) = (0u64, 0u64);
    let mut failure: Option<(u64, String)> = None;
    for event in rx {
        let tick = matches!(event, Event::Tick { .. });
        conv.convert(event, &mut out);
        if let Some((failed, _)) = &mut failure {
            *failed += out.len() as u64;
            out.clear();
            continue;
        }
        for m in out.drain(..) {
            match put(&mut w, &mut channels, &mut schemas, &m) {
                Ok(()) => written += 1,
                Err(e) => {
                    failure = Some((1, e.to_string()));
                    break;
                }
            }
        }
        if let Some((failed, _)) = &mut failure {
            *failed += out.len() as u64;
            out.clear();
            continue;
        }
        if tick {
            ticks += 1;
            if ticks % FLUSH_TICKS == 0 {
                if let Err(e) = w.flush() {
                    failure = Some((0, e.to_string()));
                }
            }
        }
    }
    if failure.is_none() {
        if let Err(e) = w.finish() {
            failure = Some((0, e.to_string()));
        }
    }
    match failure {
        None => Ok(written),
        Some(f) => Err(f),
    }
}

/// Writes one message, adding its schema and channel the first time.
fn put(
    w: &mut mcap::Writer<BufWriter<File>>,
    channels: &mut HashMap<String, (u16, u32)>,
    schemas: &mut HashMap<String, u16>,
    m: &Message,
) -> mcap::McapResult<()> {
    let (channel, seq) = match channels.get_mut(&m.topic) {
        Some(c) => c,
        None => {
            let (schema, encoding) = (m.describe)();
            let schema_id = match schema {
                None => 0,
                Some(s) => match schemas.get(&s.name) {
                    Some(&id) => id,
                    None => {
                        let id = w.add_schema(&s.name, &s.encoding, &s.data)?;
                        schemas.insert(s.name.clone(), id);
                        id
                    }
                },
            };
            let id = w.add_channel(schema_id, &m.topic, &encoding, &BTreeMap::new())?;
            channels.entry(m.topic.clone()).or_insert((id, 0))
        }
    };
    *seq += 1;
    w.write_to_known_channel(
        &MessageHeader {
            channel_id: *channel,
            sequence: *seq,
            log_time: m.time,
            publish_time: m.time,
        },
        &m.data,
    )
}

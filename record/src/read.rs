//! Reading a recording back: its [`RunInfo`], the `/wire` traffic and the
//! episode summary, for `hhma replay`. A file that is not an MCAP file, is
//! not an hhma recording, or comes from another format or wire version is
//! refused with one line naming the file and what was expected; a truncated
//! file (its sim was killed) reads up to its last whole chunk and says so.

use crate::messages::FORMAT;
use crate::run_info::{PolicyRef, RunInfo, METADATA};
use hhma_agents::mission::EpisodeResult;
use hhma_links::{wire, Run};
use mcap::read::{ChunkFlattener, Options};
use mcap::records::Record;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Why a file cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read the recording {file}: {source}")]
    Io {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{file} is not an MCAP file (it does not start with MCAP's magic bytes)")]
    NotMcap { file: PathBuf },
    #[error("{file} is an MCAP file but not an hhma recording (no `hhma` metadata record before its first message)")]
    Foreign { file: PathBuf },
    #[error("{file} is hhma recording format {got}; this build reads format {FORMAT} (record it again with this build)")]
    Format { file: PathBuf, got: String },
    #[error("{file} was recorded with wire version {got}; this build speaks wire version {} (record it again with this build)", wire::VERSION)]
    Wire { file: PathBuf, got: String },
    #[error("{file}: bad `{key}`: {why}")]
    Metadata {
        file: PathBuf,
        key: &'static str,
        why: String,
    },
    #[error("{file}: {why} after {messages} messages")]
    Damaged {
        file: PathBuf,
        messages: usize,
        why: String,
    },
}

/// One message of the `/wire` channel, with its sim time.
#[derive(Clone, Debug, PartialEq)]
pub struct WireRecord {
    /// Sim time, ns from the episode's start (the MCAP log time).
    pub time: u64,
    pub key: String,
    pub payload: Vec<u8>,
    pub attachment: Vec<u8>,
}

/// [`WireMessage`](crate::messages::WireMessage)'s protobuf fields, to
/// decode them (the writer's derive only encodes).
#[derive(Clone, PartialEq, prost::Message)]
struct WireFields {
    #[prost(string, tag = "1")]
    key: String,
    #[prost(bytes = "vec", tag = "2")]
    payload: Vec<u8>,
    #[prost(bytes = "vec", tag = "3")]
    attachment: Vec<u8>,
}

/// A recording read back.
#[derive(Debug)]
pub struct Recording {
    pub file: PathBuf,
    pub info: RunInfo,
    /// The scenario fingerprint the metadata holds.
    pub scenario_hash: String,
    /// Every `/wire` message, in file order.
    pub wire: Vec<WireRecord>,
    /// The `/episode` summary; `None` when the run did not finish.
    pub episode: Option<EpisodeResult>,
    /// Messages of every channel read.
    pub messages: usize,
    /// Why the file ended before its end magic (a killed writer), if it did.
    pub truncated: Option<String>,
}

impl Recording {
    /// Reads `file` whole.
    ///
    /// # Errors
    /// See [`ReadError`]: each names the file and what was expected.
    pub fn open(file: &Path) -> Result<Recording, ReadError> {
        let bytes = std::fs::read(file).map_err(|source| ReadError::Io {
            file: file.into(),
            source,
        })?;
        read(file, &bytes)
    }
}

impl Recording {
    /// The run the recording's keys are under (`in-process` for an
    /// in-process recording), read off its first `/wire` key.
    ///
    /// # Errors
    /// No wire traffic, or a first key that is not an hhma key; each names
    /// the file.
    pub fn run(&self) -> Result<Run, ReadError> {
        let bad = |why: String| ReadError::Metadata {
            file: self.file.clone(),
            key: "/wire",
            why,
        };
        let first = self
            .wire
            .first()
            .ok_or_else(|| bad("no messages to replay".into()))?;
        let name = first
            .key
            .strip_prefix("hhma/")
            .and_then(|r| r.split('/').next())
            .unwrap_or("");
        Run::new(name).map_err(|e| bad(format!("key '{}': {e}", first.key)))
    }
}

/// Reads a recording from its bytes; `file` names it in errors.
pub fn read(file: &Path, bytes: &[u8]) -> Result<Recording, ReadError> {
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(ReadError::NotMcap { file: file.into() });
    }
    let records = ChunkFlattener::new_with_options(bytes, Options::IgnoreEndMagic.into())
        .map_err(|e| damaged(file, 0, &e))?;
    let mut topics: HashMap<u16, String> = HashMap::new();
    let (mut meta, mut wire, mut episode) = (None, Vec::new(), None);
    let (mut messages, mut truncated) = (0usize, None);
    for record in records {
        let record = match record {
            Ok(r) => r,
            Err(e) if meta.is_some() => {
                truncated = Some(e.to_string());
                break;
            }
            Err(e) => return Err(damaged(file, messages, &e)),
        };
        match record {
            Record::Metadata(m) if m.name == METADATA && meta.is_none() => {
                meta = Some(m.metadata);
            }
            Record::Channel(c) => {
                topics.insert(c.id, c.topic);
            }
            Record::Message { header, data } => {
                if meta.is_none() {
                    return Err(ReadError::Foreign { file: file.into() });
                }
                messages += 1;
                match topics.get(&header.channel_id).map(String::as_str) {
                    Some("/wire") => {
                        let w = <WireFields as prost::Message>::decode(&data[..])
                            .map_err(|e| damaged(file, messages, &e))?;
                        wire.push(WireRecord {
                            time: header.log_time,
                            key: w.key,
                            payload: w.payload,
                            attachment: w.attachment,
                        });
                    }
                    Some("/episode") => {
                        episode = Some(
                            serde_json::from_slice(&data)
                                .map_err(|e| damaged(file, messages, &e))?,
                        );
                    }
                    Some(_) => {}
                    None => return Err(damaged(file, messages, &"a message on no channel")),
                }
            }
            _ => {}
        }
    }
    let meta = meta.ok_or_else(|| ReadError::Foreign { file: file.into() })?;
    let (info, scenario_hash) = run_info(file, &meta)?;
    Ok(Recording {
        file: file.into(),
        info,
        scenario_hash,
        wire,
        episode,
        messages,
        truncated,
    })
}

fn damaged(file: &Path, messages: usize, e: &dyn std::fmt::Display) -> ReadError {
    ReadError::Damaged {
        file: file.into(),
        messages,
        why: e.to_string(),
    }
}

/// The [`RunInfo`] of an `hhma` metadata record, versions checked first.
fn run_info(
    file: &Path,
    m: &std::collections::BTreeMap<String, String>,
) -> Result<(RunInfo, String), ReadError> {
    let get = |key| m.get(key).map(String::as_str);
    let bad = |key, why: String| ReadError::Metadata {
        file: file.into(),
        key,
        why,
    };
    match get("format") {
        Some(FORMAT) => {}
        got => {
            return Err(ReadError::Format {
                file: file.into(),
                got: got.unwrap_or("(none)").into(),
            })
        }
    }
    if get("wire") != Some(&wire::VERSION.to_string()) {
        return Err(ReadError::Wire {
            file: file.into(),
            got: get("wire").unwrap_or("(none)").into(),
        });
    }
    let scenario = toml::from_str(get("scenario.toml").unwrap_or(""))
        .map_err(|e| bad("scenario.toml", e.to_string()))?;
    let policies: Vec<PolicyRef> = serde_json::from_str(get("policies").unwrap_or("[]"))
        .map_err(|e| bad("policies", e.to_string()))?;
    let seed = get("seed")
        .map(str::parse)
        .transpose()
        .map_err(|e: std::num::ParseIntError| bad("seed", e.to_string()))?;
    let info = RunInfo {
        scenario,
        seed,
        planner: get("planner").map(str::to_string),
        policies,
    };
    Ok((info, get("scenario.hash").unwrap_or("").to_string()))
}

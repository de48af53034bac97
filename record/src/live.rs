//! The live view: the recording's channels served over the Foxglove WebSocket
//! protocol while the episode runs (docs/architecture.md#recording).
//!
//! The conversion thread that writes the MCAP file logs the very same
//! [`Message`]s here, on a channel per topic created with the topic's schema
//! the first time it appears, stamped with sim time; the app's clock follows
//! sim time through the protocol's `time` messages. Logging never waits: a
//! channel nobody subscribed to costs a check, and the server drops the oldest
//! of a client's queued messages when that client falls behind.

use crate::convert::Message;
use foxglove::websocket::Capability;
use foxglove::WebSocketServerHandle;
use foxglove::{Context, FoxgloveError, PartialMetadata, RawChannel, WebSocketServer};
use std::collections::{HashMap, HashSet};
use std::net::{IpAddr, SocketAddr, TcpListener};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How often, at most, clients are told the sim time: each `time` message
/// goes on a client's control queue, which disconnects the client when full,
/// and lockstep runs thousands of ticks a second.
pub const TIME_EVERY: Duration = Duration::from_millis(50);

/// A live view that could not be served, naming its address.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("--foxglove {0}: expected IP:PORT, e.g. 127.0.0.1:8765")]
    Address(String),
    #[error("cannot serve the live view on {addr}: {source}")]
    Serve {
        addr: String,
        source: std::io::Error,
    },
    #[error("cannot serve the live view on {addr}: {source}")]
    Server { addr: String, source: FoxgloveError },
}

/// `addr` as a socket address (an IP, not a host name: the server binds it
/// as given).
///
/// # Errors
/// `addr` is not `IP:PORT`.
pub fn address(addr: &str) -> Result<SocketAddr, LiveError> {
    addr.parse()
        .map_err(|_| LiveError::Address(addr.to_string()))
}

/// Whether `addr` can be served: parses it and binds it for a moment, for a
/// launcher to refuse a bad or occupied address before it starts the
/// process that serves it.
///
/// # Errors
/// `addr` is not `IP:PORT`, or cannot be bound.
pub fn check(addr: &str) -> Result<SocketAddr, LiveError> {
    let a = address(addr)?;
    TcpListener::bind(a).map_err(|source| LiveError::Serve {
        addr: addr.to_string(),
        source,
    })?;
    Ok(a)
}

/// A Foxglove WebSocket server with one channel per recording topic.
pub struct LiveView {
    addr: SocketAddr,
    ctx: Arc<Context>,
    server: WebSocketServerHandle,
    channels: HashMap<String, Arc<RawChannel>>,
    /// Topics whose channel could not be built: warned about once, then
    /// skipped without a retry per message.
    refused: HashSet<String>,
    /// The latest sim time logged (ns), and when clients were last told it.
    latest: u64,
    told: Option<Instant>,
    messages: u64,
}

impl LiveView {
    /// Binds `addr` and starts serving on the current tokio runtime; no
    /// channel is advertised until its first message.
    ///
    /// # Errors
    /// `addr` is not `IP:PORT`, or cannot be bound.
    pub async fn serve(addr: &str) -> Result<LiveView, LiveError> {
        let a = address(addr)?;
        // The server binds `format!("{host}:{port}")`.
        let host = match a.ip() {
            IpAddr::V4(ip) => ip.to_string(),
            IpAddr::V6(ip) => format!("[{ip}]"),
        };
        let ctx = Context::new();
        let server = WebSocketServer::new()
            .name("hhma")
            .context(&ctx)
            .capabilities([Capability::Time])
            .bind(host, a.port())
            .start()
            .await
            .map_err(|e| match e {
                FoxgloveError::Bind(source) => LiveError::Serve {
                    addr: addr.to_string(),
                    source,
                },
                source => LiveError::Server {
                    addr: addr.to_string(),
                    source,
                },
            })?;
        Ok(LiveView {
            addr: SocketAddr::new(a.ip(), server.port()),
            ctx,
            server,
            channels: HashMap::new(),
            refused: HashSet::new(),
            latest: 0,
            told: None,
            messages: 0,
        })
    }

    /// Where clients connect (`ws://127.0.0.1:8765`), the port resolved.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// Messages logged so far, whether or not a client took them.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server.client_count()
    }

    /// Logs one event's messages, each on its topic's channel, and tells the
    /// clients the sim time when [`TIME_EVERY`] has passed.
    pub(crate) fn log(&mut self, out: &[Message]) {
        for m in out {
            let channel = match self.channels.get(&*m.topic) {
                Some(c) => c,
                None if self.refused.contains(&*m.topic) => continue,
                None => {
                    let (schema, encoding) = (m.describe)();
                    let built = self
                        .ctx
                        .channel_builder(&*m.topic)
                        .schema(schema)
                        .message_encoding(encoding)
                        .build_raw();
                    match built {
                        Ok(c) => self.channels.entry(m.topic.to_string()).or_insert(c),
                        Err(e) => {
                            tracing::warn!(
                                "live view: no channel for {}: {e}; its messages are not served",
                                m.topic
                            );
                            self.refused.insert(m.topic.to_string());
                            continue;
                        }
                    }
                }
            };
            channel.log_with_meta(&m.data, PartialMetadata::with_log_time(m.time));
            self.latest = self.latest.max(m.time);
            self.messages += 1;
        }
        if !out.is_empty() && self.told.is_none_or(|t| t.elapsed() >= TIME_EVERY) {
            self.server.broadcast_time(self.latest);
            self.told = Some(Instant::now());
        }
    }

    /// Tells the clients the last sim time logged (the queue is closed:
    /// the episode is over).
    pub(crate) fn end(&mut self) {
        self.server.broadcast_time(self.latest);
    }

    /// Stops serving (the clients' connections are closed).
    pub fn close(self) {
        self.server.stop().detach_all();
    }
}

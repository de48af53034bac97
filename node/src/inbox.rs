//! Sample intake: every subscription of a node feeds one bounded channel, so
//! the node's single task sees all its inputs in one place and owns all its
//! state (no locks), and hands them to its sans-IO core as
//! [`hhma_rehearsal::Input`].
//!
//! The channel is bounded (docs/architecture.md#trust-boundary): a peer that
//! publishes faster than the node's core reads cannot grow the node's memory.
//! What does not fit is shed at once, in Zenoh's callback, and counted; the
//! node's loop reports the count to its drop log under `overflow`.

use anyhow::Result;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use tokio::sync::mpsc;
use zenoh::sample::SampleKind;
use zenoh::Session;

pub use hhma_rehearsal::Input as Incoming;

/// Samples a node holds unread at most: far above one tick's traffic (about
/// 140 messages for eight formations), so only a flood fills it.
pub const CAPACITY: usize = 16_384;

/// A subscription; it lasts as long as this value.
pub type Subscription = zenoh::pubsub::Subscriber<()>;

/// The sending side of a node's inbox, shared by its subscriptions.
#[derive(Clone, Debug)]
pub struct Inbox {
    tx: mpsc::Sender<Incoming>,
    shed: Arc<AtomicU64>,
}

impl Inbox {
    /// An inbox of [`CAPACITY`] samples and the receiver the node reads.
    pub fn new() -> (Self, mpsc::Receiver<Incoming>) {
        let (tx, rx) = mpsc::channel(CAPACITY);
        let shed = Arc::new(AtomicU64::new(0));
        (Inbox { tx, shed }, rx)
    }

    fn push(&self, m: Incoming) {
        // Full: shed and count. Closed: the node is shutting down, nothing to do.
        if let Err(mpsc::error::TrySendError::Full(_)) = self.tx.try_send(m) {
            self.shed.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Samples shed because the inbox was full, since the last call.
    pub fn take_shed(&self) -> u64 {
        self.shed.swap(0, Ordering::Relaxed)
    }
}

fn err(key: &str, e: zenoh::Error) -> anyhow::Error {
    anyhow::anyhow!("subscribing to '{key}': {e}")
}

/// Subscribes to `key`, forwarding every sample to `inbox`.
pub async fn subscribe(session: &Session, key: &str, inbox: Inbox) -> Result<Subscription> {
    let sub = session
        .declare_subscriber(key.to_string())
        .callback(move |s| {
            inbox.push(Incoming::Sample {
                key: s.key_expr().as_str().to_string(),
                payload: s.payload().to_bytes().into_owned(),
                attachment: s.attachment().map(|a| a.to_bytes().into_owned()),
            });
        })
        .await
        .map_err(|e| err(key, e))?;
    Ok(sub)
}

/// Subscribes to the liveliness tokens matching `key`, the present ones included.
pub async fn liveliness(session: &Session, key: &str, inbox: Inbox) -> Result<Subscription> {
    let sub = session
        .liveliness()
        .declare_subscriber(key.to_string())
        .history(true)
        .callback(move |s| {
            inbox.push(Incoming::Liveliness {
                key: s.key_expr().as_str().to_string(),
                alive: s.kind() == SampleKind::Put,
            });
        })
        .await
        .map_err(|e| err(key, e))?;
    Ok(sub)
}

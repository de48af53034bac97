//! Sample intake: every subscription of a node feeds one channel, so the node's
//! single task sees all its inputs in one place and owns all its state (no locks),
//! and hands them to its sans-IO core as [`hhma_rehearsal::Input`].

use anyhow::Result;
use tokio::sync::mpsc::UnboundedSender;
use zenoh::sample::SampleKind;
use zenoh::Session;

pub use hhma_rehearsal::Input as Incoming;

/// A subscription; it lasts as long as this value.
pub type Subscription = zenoh::pubsub::Subscriber<()>;

fn err(key: &str, e: zenoh::Error) -> anyhow::Error {
    anyhow::anyhow!("subscribing to '{key}': {e}")
}

/// Subscribes to `key`, forwarding every sample to `tx`.
pub async fn subscribe(
    session: &Session,
    key: &str,
    tx: UnboundedSender<Incoming>,
) -> Result<Subscription> {
    let sub = session
        .declare_subscriber(key.to_string())
        .callback(move |s| {
            // A closed channel means the node is shutting down: nothing to do.
            let _ = tx.send(Incoming::Sample {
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
pub async fn liveliness(
    session: &Session,
    key: &str,
    tx: UnboundedSender<Incoming>,
) -> Result<Subscription> {
    let sub = session
        .liveliness()
        .declare_subscriber(key.to_string())
        .history(true)
        .callback(move |s| {
            let _ = tx.send(Incoming::Liveliness {
                key: s.key_expr().as_str().to_string(),
                alive: s.kind() == SampleKind::Put,
            });
        })
        .await
        .map_err(|e| err(key, e))?;
    Ok(sub)
}

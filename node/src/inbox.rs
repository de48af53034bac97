//! Sample intake: every subscription of a node feeds one channel, so the node's
//! single task sees all its inputs in one place and owns all its state (no locks).

use anyhow::Result;
use tokio::sync::mpsc::UnboundedSender;
use zenoh::sample::SampleKind;
use zenoh::Session;

/// One received message.
#[derive(Debug)]
pub enum Incoming {
    /// A publication: its key, payload and attachment bytes.
    Sample {
        key: String,
        payload: Vec<u8>,
        attachment: Option<Vec<u8>>,
    },
    /// A liveliness token appeared (`alive`) or vanished.
    Liveliness { key: String, alive: bool },
}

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

/// The key and envelope of a sample, or `None` after counting why it cannot be
/// used (a key outside the scheme, bytes that are not an envelope): the prologue
/// every node's intake starts with.
pub fn open(
    run: &hhma_links::Run,
    drops: &mut crate::drops::DropLog,
    key: &str,
    payload: &[u8],
) -> Option<(hhma_links::Key, hhma_links::wire::Envelope)> {
    use crate::drops::Cause;
    let parsed = hhma_links::Key::parse(run, key)
        .map_err(|e| drops.drop(Cause::UnknownKey, key, e))
        .ok()?;
    let env = hhma_links::wire::decode(payload)
        .map_err(|e| drops.drop(Cause::Undecodable, key, e))
        .ok()?;
    Some((parsed, env))
}

/// The sample's attachment as the tag `what`, or `None` after counting a
/// [`Cause::BadTag`](crate::drops::Cause::BadTag) drop.
pub fn tag<T: serde::de::DeserializeOwned>(
    drops: &mut crate::drops::DropLog,
    key: &str,
    attachment: Option<&[u8]>,
    what: &'static str,
) -> Option<T> {
    crate::tags::decode(attachment, what)
        .map_err(|e| drops.drop(crate::drops::Cause::BadTag, key, e))
        .ok()
}

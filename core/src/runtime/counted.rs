//! [`Counted`], [`Counters`]: publishers that count what they sent, per key expression (the demo
//! summary's `messages_published`).

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use super::lock;
use crate::msg::Topic;
use crate::msg::schema::WireMessage;
use crate::net::{NetError, Node, TypedPublisher};

/// A publisher that counts what it sent; a failed put is logged, never fatal to a loop.
pub struct Counted<M> {
    publisher: TypedPublisher<M>,
    key: String,
    sent: Arc<AtomicU64>,
}

impl<M: WireMessage> Counted<M> {
    /// Publishes one message.
    pub fn put(&self, m: &M) {
        match self.publisher.put(m) {
            Ok(()) => {
                self.sent.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => tracing::warn!(key = %self.key, error = %e, "publish failed"),
        }
    }
}

/// Per-key publication counters shared by the nodes of a process.
#[derive(Default, Clone)]
pub struct Counters(Arc<Mutex<BTreeMap<String, Arc<AtomicU64>>>>);

impl Counters {
    /// A counted publisher of `M` on `topic`.
    pub fn publisher<M: WireMessage>(
        &self,
        node: &Node,
        topic: Topic,
    ) -> Result<Counted<M>, NetError> {
        let key = topic.key(node.robot());
        let sent = Arc::clone(lock(&self.0).entry(key.clone()).or_default());
        Ok(Counted {
            publisher: node.publisher::<M>(topic)?,
            key,
            sent,
        })
    }

    /// Messages sent per key so far.
    pub fn snapshot(&self) -> BTreeMap<String, u64> {
        lock(&self.0)
            .iter()
            .map(|(k, v)| (k.clone(), v.load(Ordering::Relaxed)))
            .collect()
    }
}

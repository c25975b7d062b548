//! The learner's credit to each actor, published off the learner's loop.
//!
//! The loop decides each actor's credit ([`CreditBoard::set`]); a task of its own on the
//! learner's runtime publishes it at once and then again every [`CREDIT_HEARTBEAT`], whatever
//! the loop is doing. So an actor hears its credit while the loop is in a long training round,
//! and one that hears none at all for a while (`csr actor --credit-silence`) can take it that
//! the learner's messages no longer reach it. Credits are published with zenoh's `Drop`
//! congestion control: the next one replaces a dropped one 200 ms later, and a put never waits
//! on a dead actor's link (a second pusher blocked on that link beside the loop's bundles made
//! zenoh close a live actor's link in `tests/compose.rs`).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use csr_protocol::{Credit, Node, Publisher};
use tokio::sync::Notify;

/// How often every actor's credit goes out again when it has not changed.
pub const CREDIT_HEARTBEAT: Duration = Duration::from_millis(200);

/// The newest credit of every actor the learner grants to, and the task that publishes them.
#[derive(Debug)]
pub struct CreditBoard {
    shared: Arc<Shared>,
    task: tokio::task::JoinHandle<()>,
}

#[derive(Debug, Default)]
struct Shared {
    credits: Mutex<HashMap<String, Credit>>,
    changed: Notify,
}

impl Shared {
    fn credits(&self) -> MutexGuard<'_, HashMap<String, Credit>> {
        // The map is replaced whole per actor, so a panic mid-update leaves nothing half done.
        self.credits.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl CreditBoard {
    /// Starts the publishing task on `runtime`; it publishes through `node`.
    pub fn start(runtime: &tokio::runtime::Handle, node: Node) -> Self {
        let shared = Arc::new(Shared::default());
        let task = runtime.spawn(publish(node, Arc::clone(&shared)));
        Self { shared, task }
    }

    /// Makes `credit` its actor's credit; a changed one goes out at once.
    pub fn set(&self, credit: Credit) {
        let mut credits = self.shared.credits();
        if credits.get(&credit.actor_id) != Some(&credit) {
            credits.insert(credit.actor_id.clone(), credit);
            self.shared.changed.notify_one();
        }
    }

    /// Stops publishing credit to `actor_id`.
    pub fn remove(&self, actor_id: &str) {
        self.shared.credits().remove(actor_id);
    }
}

impl Drop for CreditBoard {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// Publishes every credit on the board, on a change or every [`CREDIT_HEARTBEAT`]. A failed
/// declaration or put is logged and tried again on the next beat.
async fn publish(node: Node, shared: Arc<Shared>) {
    let mut publishers: HashMap<String, Publisher<Credit>> = HashMap::new();
    loop {
        let credits: Vec<Credit> = shared.credits().values().cloned().collect();
        publishers.retain(|id, _| credits.iter().any(|c| &c.actor_id == id));
        for credit in &credits {
            let id = &credit.actor_id;
            if !publishers.contains_key(id) {
                let declared = match node.keys().credit(id) {
                    Ok(key) => node.dropping_publisher(key).await,
                    Err(err) => Err(err),
                };
                match declared {
                    Ok(publisher) => {
                        publishers.insert(id.clone(), publisher);
                    }
                    Err(err) => {
                        tracing::warn!(actor = %id, %err, "cannot declare a credit publisher");
                        continue;
                    }
                }
            }
            if let Err(err) = publishers[id].put(credit).await {
                tracing::warn!(actor = %id, %err, "cannot publish a credit");
            }
        }
        // A change wakes the task at once (a change during the puts leaves a permit).
        let _ = tokio::time::timeout(CREDIT_HEARTBEAT, shared.changed.notified()).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use csr_protocol::bench::antmaze_shapes;
    use csr_protocol::{Codec, Keys, free_loopback_endpoint, open, peer_config};

    #[test]
    fn a_credit_goes_out_on_every_beat_while_the_loop_is_busy_and_stops_when_removed() {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        let endpoint = free_loopback_endpoint().unwrap();
        let keys = Keys::new("credits").unwrap();
        let node = |listen: &[String], connect: &[String]| {
            let session = runtime
                .block_on(open(peer_config(listen, connect).unwrap()))
                .unwrap();
            Node::new(session, keys.clone(), Codec::default(), antmaze_shapes())
        };
        let learner = node(std::slice::from_ref(&endpoint), &[]);
        let actor = node(&[], std::slice::from_ref(&endpoint));
        let heard = runtime
            .block_on(actor.subscribe::<Credit>(keys.credit("a").unwrap()))
            .unwrap();
        let board = CreditBoard::start(runtime.handle(), learner);
        let credit = Credit {
            actor_id: "a".into(),
            instance: 7,
            allowed_env_steps: 500,
            policy_version: 0,
        };
        board.set(credit.clone());
        // This thread sleeps, as the learner's loop does not call in during a training round.
        std::thread::sleep(Duration::from_secs(2));
        let drain = || {
            let mut count = 0;
            while let Some(got) = heard.try_recv().unwrap() {
                assert_eq!(got, credit);
                count += 1;
            }
            count
        };
        let count = drain();
        assert!(count >= 3, "{count} credits in 2 s, one due every 200 ms");
        board.remove("a");
        std::thread::sleep(Duration::from_millis(500));
        drain();
        std::thread::sleep(Duration::from_millis(600));
        assert_eq!(drain(), 0, "a removed actor gets no more credit");
    }
}

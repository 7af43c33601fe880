//! Which plants are online, from the liveliness tokens they hold, and when each was last seen.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use ilc_proto::Keys;
use zenoh::sample::SampleKind;

use crate::clock::unix_ms;
use crate::Error;

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Seen {
    pub online: bool,
    /// Time of the last report, or of the token's disappearance, whichever is later.
    pub last_seen_ms: Option<u64>,
}

#[derive(Debug, Clone, Default)]
pub struct Presence {
    axes: Arc<Mutex<HashMap<String, Seen>>>,
}

impl Presence {
    pub fn get(&self, axis: &str) -> Seen {
        self.lock().get(axis).copied().unwrap_or_default()
    }

    /// A report from the axis's plant arrived now.
    pub fn report(&self, axis: &str, now_ms: u64) {
        self.lock()
            .entry(axis.to_string())
            .or_default()
            .last_seen_ms = Some(now_ms);
    }

    pub fn set_online(&self, axis: &str, online: bool, now_ms: u64) {
        let mut axes = self.lock();
        let seen = axes.entry(axis.to_string()).or_default();
        seen.online = online;
        if !online {
            seen.last_seen_ms = Some(now_ms);
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Seen>> {
        // The map holds plain values, so a panic elsewhere cannot leave it inconsistent.
        self.axes.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Follows the plant tokens of `keys` on `session` until the session closes.
    pub async fn watch(
        &self,
        session: &zenoh::Session,
        keys: &Keys,
    ) -> Result<tokio::task::JoinHandle<()>, Error> {
        let subscriber = session
            .liveliness()
            .declare_subscriber(keys.plant_tokens())
            .history(true)
            // The task is aborted at shutdown, when plants may still come or go.
            .with(ilc_link::QuietFifo)
            .await
            .map_err(|e| {
                Error::Link(ilc_link::Error::Zenoh {
                    what: "subscribe to plant tokens".into(),
                    reason: e.to_string(),
                })
            })?;
        let presence = self.clone();
        let keys = keys.clone();
        Ok(tokio::spawn(async move {
            while let Ok(sample) = subscriber.recv_async().await {
                let Some(axis) = keys.axis_of(sample.key_expr().as_str()) else {
                    continue;
                };
                let online = sample.kind() == SampleKind::Put;
                tracing::info!(axis, online, "plant token changed");
                presence.set_online(axis, online, unix_ms());
            }
        }))
    }
}

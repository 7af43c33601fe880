//! Reading liveliness tokens: who is there now (servers, plants, owners of an axis).
//!
//! A liveliness query ends in one of three ways, and a reader must tell them apart. Zenoh
//! closes the reply channel once every replier has answered: the keys are then the whole
//! picture. A query that times out ends with an error reply ("Timeout") after the replies
//! that did come: what came is only part of it. And a channel that stays open past the
//! timeout and a short grace means the same. [`read`] keeps all three apart; [`any`] stops
//! at the first token.

use std::time::Duration;

use zenoh::Session;

use crate::{Error, QuietFifo, QuietUnbounded};

/// How long past its timeout a query's channel may stay open before it counts as unfinished
/// (for every query of the link, requests as well as token reads).
pub const GRACE: Duration = Duration::from_millis(200);

/// The keys of the tokens a query saw.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tokens {
    pub keys: Vec<String>,
    /// `Some(why)` when the query did not finish: `keys` may then be missing some.
    pub unfinished: Option<String>,
}

/// The keys of the tokens matching `key_expr`, read until the query ends or `timeout` (and
/// [`GRACE`]) passes. Only a query that could not be sent is an error.
pub async fn read(session: &Session, key_expr: &str, timeout: Duration) -> Result<Tokens, Error> {
    let replies = session
        .liveliness()
        .get(key_expr)
        .timeout(timeout)
        .with(QuietUnbounded)
        .await
        .map_err(|e| Error::zenoh(format!("query liveliness {key_expr}"), e))?;
    let deadline = tokio::time::Instant::now() + timeout + GRACE;
    let mut keys = Vec::new();
    loop {
        match tokio::time::timeout_at(deadline, replies.recv_async()).await {
            Ok(Ok(reply)) => match reply.result() {
                Ok(sample) => keys.push(sample.key_expr().as_str().to_string()),
                Err(e) => {
                    let reason = e.payload().try_to_string().unwrap_or_default();
                    return Ok(Tokens {
                        keys,
                        unfinished: Some(format!("an error reply: {reason:?}")),
                    });
                }
            },
            Ok(Err(_)) => {
                return Ok(Tokens {
                    keys,
                    unfinished: None,
                })
            }
            Err(_) => {
                return Ok(Tokens {
                    keys,
                    unfinished: Some(format!(
                        "the query did not end within {:?}",
                        timeout + GRACE
                    )),
                })
            }
        }
    }
}

/// Whether any token matching `key_expr` is visible within `timeout`: the first one is enough.
pub async fn any(session: &Session, key_expr: &str, timeout: Duration) -> Result<bool, Error> {
    let replies = session
        .liveliness()
        .get(key_expr)
        .timeout(timeout)
        // Replies after the first go nowhere once this returns.
        .with(QuietFifo)
        .await
        .map_err(|e| Error::zenoh(format!("query liveliness {key_expr}"), e))?;
    let deadline = tokio::time::Instant::now() + timeout + GRACE;
    while let Ok(Ok(reply)) = tokio::time::timeout_at(deadline, replies.recv_async()).await {
        if reply.result().is_ok() {
            return Ok(true);
        }
    }
    Ok(false)
}

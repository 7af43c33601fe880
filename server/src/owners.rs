//! Which server serves which axis, from the liveliness tokens under `<ns>/owner/`.
//!
//! Several servers may share a namespace, each serving its own shard of axes. A server
//! serves an axis only while it holds the axis's owner token
//! `<ns>/owner/axis/<id>/<name>/<zid>` (`<zid>` its Zenoh session id, for plants to check a
//! reply's source against), and declares that token only once it answers the axis's keys; about an axis another
//! server serves (or served: one that is down still owns its axes) it says nothing. To get
//! an owner token a server **claims** the axis, at start-up for the axes of its file and
//! store, and on `CreateAxis`:
//!
//! 1. declare the claim token `<ns>/owner/claim/<id>/<name>` and wait [`SETTLE`];
//! 2. read every token under `<ns>/owner/` (a liveliness query, sent on the same link after
//!    our own declaration and answered by the router or by the peers that hold the tokens):
//!    - another server's owner token: refuse the axis, naming that server;
//!    - a claim by a server whose name sorts before ours: withdraw our claim, wait;
//!    - our claim withdrawn and nobody's before ours: declare it again, wait;
//!    - a claim by a name sorting after ours: wait for that server to withdraw;
//!    - nothing else: we win;
//!
//!    and after [`POLL`] read again;
//! 3. the winner starts serving, declares its owner token, then withdraws its claim.
//!
//! Two winners are impossible. From its claim on, a server holds a claim or an owner token
//! without a gap, and it reads only while its claim is declared. A read counts only when it
//! completes: a liveliness query that timed out (Zenoh then sends a "Timeout" error reply
//! after the replies that came) is read again, and past the deadline the claim fails, as the
//! server's start does. Say A's winning read missed B's tokens: it reached the holder of B's
//! tokens before B's claim, so B's own winning read, sent after that claim, reached the holder
//! of A's tokens after A's read left it, where A's claim or owner token already was: B cannot
//! have won. Servers that start within [`SETTLE`] of each other all see each other's claims
//! (less the time a token takes to reach the router), so the one whose name sorts first serves
//! the axis, whoever was a millisecond earlier. A server that is still contested one link
//! timeout after its claim refuses the axis, naming the other claimant.
//!
//! Through several routers a read may be answered from a router's copy of tokens declared at
//! another. Two winners then need A's read to miss B's claim and B's read to miss A's claim
//! or owner token; each read comes at least [`SETTLE`] after its own claim, so one of those
//! tokens must take longer than [`SETTLE`] to cross from router to router. Should it happen,
//! each server sees the other's owner token and logs an error naming it.
//!
//! A refused axis stays in the store untouched; the server holds
//! `<ns>/owner/refused/<id>/<name>` meanwhile, so that `ilc-client status` can show it.
//!
//! **Memory across restarts.** A server that is down holds no tokens, so a server that
//! starts while another is down would see nothing and take the sleeping server's axes with
//! fresh state. Each server therefore records in its store (`owners` table) every axis it
//! has seen another server serve, with that server's name, and forgets it when it serves the
//! axis itself. At start-up (and on `CreateAxis`) an axis remembered as served by server S is
//! left to S, refused naming it, until S is seen to **release** it: S's
//! `<ns>/alive/server/S` token is visible and S holds neither an owner nor a claim token for
//! the axis. A server declares its alive token only after it has declared its claims, so a
//! server that is starting never looks released. The check is made when the axis is
//! claimed: a release seen later is not acted on until this server restarts. A remembered
//! record that fails its checksum leaves the axis to nobody (refused, the record named) in
//! the same way.
//!
//! **Handover.** `HandoverAxis { axis, to }` (`ilc-client axis handover`) goes to every
//! server. Each one other than `to` remembers `to` as the axis's owner, and if it serves the
//! axis it stops serving it (its task finishes what it has queued) and withdraws its owner
//! token. Server `to` forgets whom it remembered, waits up to one link timeout for any other
//! owner token of the axis to go, then claims the axis as above, from its store or its file,
//! and answers with its status. A server that is down at the time of a handover is not
//! told: started again, it still takes the axes of its store whose new owner is down.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use ilc_proto::{Keys, Ownership};
use tokio::task::JoinHandle;
use tokio::time::Instant;
use zenoh::liveliness::LivelinessToken;
use zenoh::sample::SampleKind;

use crate::committer::Committer;
use crate::error::zenoh_err;
use crate::store::Write;
use crate::Error;

/// How long a claim stands before its first read: servers started this close together are
/// told apart by name, not by who came first.
pub const SETTLE: Duration = Duration::from_millis(250);

/// Between two reads of the tokens while a claim is contested.
pub const POLL: Duration = Duration::from_millis(50);

/// How long a server waits at start-up for another server of its name to go: longer than
/// Zenoh's default lease (10 s), after which a crashed predecessor's tokens are gone.
pub const NAME_WAIT: Duration = Duration::from_secs(12);

/// What the tokens of one axis say, other servers' only.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Others {
    pub owners: BTreeSet<String>,
    pub claims: BTreeSet<String>,
}

/// The next step of a claim, from [`decide`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Step {
    /// Another server serves the axis.
    Refuse {
        owner: String,
    },
    /// A server whose name sorts first claims it too: withdraw our claim and wait.
    Yield {
        to: String,
    },
    /// Declare our claim again (it was withdrawn) and read once more.
    Reclaim,
    /// A server whose name sorts after ours claims it: it will withdraw.
    Wait {
        for_: String,
    },
    Win,
}

/// One step of the claim of server `me` (step 2 of the module docs); `claimed` says whether
/// our claim token is declared.
pub fn decide(me: &str, others: &Others, claimed: bool) -> Step {
    if let Some(owner) = others.owners.iter().next() {
        return Step::Refuse {
            owner: owner.clone(),
        };
    }
    if let Some(first) = others.claims.iter().next().filter(|c| c.as_str() < me) {
        return Step::Yield { to: first.clone() };
    }
    if !claimed {
        return Step::Reclaim;
    }
    match others.claims.iter().next() {
        Some(later) => Step::Wait {
            for_: later.clone(),
        },
        None => Step::Win,
    }
}

/// A claim won: serve the axis, then hand this to [`Owners::own`]. Until then (or until it is
/// dropped) the server still defers the axis to nobody: its queries get no reply.
pub struct Won {
    pub axis: String,
    claim: Option<LivelinessToken>,
    state: Arc<Mutex<State>>,
}

impl Drop for Won {
    fn drop(&mut self) {
        lock(&self.state).claiming.remove(&self.axis);
    }
}

/// How one claim ended.
pub enum Claimed {
    Won(Won),
    /// Another server serves the axis (or still claimed it when the wait ran out), or it is
    /// remembered as serving it (`serving` false: down, or not seen to release it).
    Refused {
        axis: String,
        owner: String,
        serving: bool,
    },
}

pub struct Owners {
    session: zenoh::Session,
    keys: Keys,
    name: String,
    timeout: Duration,
    state: Arc<Mutex<State>>,
    watch: JoinHandle<()>,
    /// Where what is remembered of other servers' axes is stored; `None`: kept in memory, and
    /// once stopped (the server's committer ends only when every handle of it is gone).
    committer: Arc<Mutex<Option<Committer>>>,
}

#[derive(Default)]
struct State {
    /// Other servers' owner tokens now, by axis.
    owners: HashMap<String, BTreeSet<String>>,
    /// The last other server seen serving each axis, kept once its token is gone, and in the
    /// store across restarts.
    last_owner: HashMap<String, String>,
    /// Axes whose stored owner record is damaged, with the error naming it: left to nobody.
    unknown_owner: HashMap<String, String>,
    /// Axes this server is claiming.
    claiming: HashSet<String>,
    /// Axes this server refused, with the server that serves them (or is remembered as
    /// serving them: `false`).
    refused: BTreeMap<String, (String, bool)>,
    /// This server's owner and refused tokens.
    tokens: HashMap<String, LivelinessToken>,
}

impl Owners {
    /// Starts following the other servers' owner tokens, remembering `remembered` (read from
    /// the store: each axis's owner, or the error of its damaged record) and storing what it
    /// sees through `committer`. Fails if another server of this name is still visible after
    /// [`NAME_WAIT`].
    pub async fn start(
        session: &zenoh::Session,
        keys: &Keys,
        name: &str,
        timeout: Duration,
        remembered: Vec<(String, Result<String, Error>)>,
        committer: Option<Committer>,
    ) -> Result<Arc<Owners>, Error> {
        let mut state = State::default();
        for (axis, owner) in remembered {
            match owner {
                Ok(owner) => {
                    state.last_owner.insert(axis, owner);
                }
                Err(e) => {
                    tracing::error!(
                        axis,
                        "the record of who serves axis {axis:?} is damaged: {e}; this server \
                         leaves the axis to whoever serves it (hand it over with `ilc-client \
                         axis handover --axis {axis} --to NAME`)"
                    );
                    state.unknown_owner.insert(axis, crate::chain(&e));
                }
            }
        }
        let state = Arc::new(Mutex::new(state));
        let committer = Arc::new(Mutex::new(committer));
        let subscriber = session
            .liveliness()
            .declare_subscriber(keys.ownership_tokens())
            .history(true)
            // The task is aborted at shutdown, when tokens may still come or go.
            .with(ilc_link::QuietFifo)
            .await
            .map_err(|e| zenoh_err("subscribe to owner tokens", e))?;
        let watch = {
            let (keys, name, state) = (keys.clone(), name.to_string(), state.clone());
            let committer = committer.clone();
            tokio::spawn(async move {
                while let Ok(sample) = subscriber.recv_async().await {
                    let put = sample.kind() == SampleKind::Put;
                    let seen = follow(&keys, &name, &state, sample.key_expr().as_str(), put);
                    if let Some((axis, server)) = seen {
                        let committer = lock(&committer).clone();
                        remember(committer.as_ref(), &axis, Some(server)).await;
                    }
                }
            })
        };
        let owners = Arc::new(Owners {
            session: session.clone(),
            keys: keys.clone(),
            name: name.to_string(),
            timeout,
            state,
            watch,
            committer,
        });
        owners.wait_for_name().await?;
        Ok(owners)
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Whether this server says nothing about `axis` when it does not serve it: another
    /// server serves it or did, this one refused it, or is still claiming it.
    pub fn defers(&self, axis: &str) -> bool {
        let state = self.lock();
        state.claiming.contains(axis)
            || state.refused.contains_key(axis)
            || state.owners.get(axis).is_some_and(|o| !o.is_empty())
            || state.last_owner.contains_key(axis)
            || state.unknown_owner.contains_key(axis)
    }

    /// The axes this server refused, by axis id, each with the server that serves it (or is
    /// remembered as serving it: `false`).
    pub fn refused(&self) -> Vec<(String, String, bool)> {
        self.lock()
            .refused
            .iter()
            .map(|(a, (o, serving))| (a.clone(), o.clone(), *serving))
            .collect()
    }

    /// Claims `axes` (module docs); every axis ends won or refused. An axis remembered as
    /// another server's that this server has not seen it release is refused at once.
    pub async fn claim(&self, axes: &[String]) -> Result<Vec<Claimed>, Error> {
        let (mut left, free) = self.unreleased(axes).await?;
        self.lock().claiming.extend(free.iter().cloned());
        let claimed = self.settle_claims(&free).await;
        let mut state = self.lock();
        for axis in axes {
            let won = claimed.as_ref().is_ok_and(|c| {
                c.iter()
                    .any(|c| matches!(c, Claimed::Won(w) if &w.axis == axis))
            });
            if !won {
                state.claiming.remove(axis);
            }
        }
        drop(state);
        let mut claimed = claimed?;
        claimed.append(&mut left);
        Ok(claimed)
    }

    /// Splits `axes` into those left to the server remembered as serving them, which has not
    /// released them (module docs), and the others.
    async fn unreleased(&self, axes: &[String]) -> Result<(Vec<Claimed>, Vec<String>), Error> {
        let remembered: Vec<(String, String)> = {
            let state = self.lock();
            axes.iter()
                .filter_map(|a| {
                    let owner = state.last_owner.get(a).cloned();
                    let owner = owner.or_else(|| state.unknown_owner.get(a).map(|_| String::new()));
                    owner.map(|o| (a.clone(), o))
                })
                .collect()
        };
        if remembered.is_empty() {
            return Ok((Vec::new(), axes.to_vec()));
        }
        // A release needs evidence: where a read did not complete, nothing is released.
        let alive: BTreeSet<String> = match self.tokens(&self.keys.server_tokens()).await {
            Ok(keys) => Some(keys),
            Err(e) => nothing_released(e)?,
        }
        .unwrap_or_default()
        .iter()
        .filter_map(|k| self.keys.server_of(k).map(str::to_string))
        .collect();
        let view = match self.read().await {
            Ok(view) => Some(view),
            Err(e) => nothing_released(e)?,
        };
        let mut left = Vec::new();
        for (axis, owner) in remembered {
            let others = view
                .as_ref()
                .and_then(|v| v.get(&axis).cloned())
                .unwrap_or_default();
            let holds =
                view.is_none() || others.owners.contains(&owner) || others.claims.contains(&owner);
            if !owner.is_empty() && alive.contains(&owner) && !holds {
                tracing::info!(
                    axis,
                    owner,
                    "server {owner:?}, remembered as serving axis {axis:?}, is up and has \
                     released it: claiming it"
                );
            } else {
                let serving = others.owners.contains(&owner);
                left.push(Claimed::Refused {
                    axis,
                    owner,
                    serving,
                });
            }
        }
        // The released ones are forgotten once this server owns them ([`Owners::own`]).
        let free = axes
            .iter()
            .filter(|a| {
                !left
                    .iter()
                    .any(|c| matches!(c, Claimed::Refused { axis, .. } if axis == *a))
            })
            .cloned()
            .collect();
        Ok((left, free))
    }

    async fn settle_claims(&self, axes: &[String]) -> Result<Vec<Claimed>, Error> {
        let mut pending: BTreeMap<String, Option<LivelinessToken>> = BTreeMap::new();
        for axis in axes {
            pending.insert(axis.clone(), Some(self.declare_claim(axis).await?));
        }
        tokio::time::sleep(SETTLE).await;
        let deadline = Instant::now() + self.timeout;
        let mut out = Vec::with_capacity(axes.len());
        while !pending.is_empty() {
            let view = match self.read().await {
                Ok(view) => view,
                // No evidence that nobody else claims: read again, and past the deadline
                // give up (the claims are withdrawn as they drop).
                Err(e @ Error::TokensUnread { .. }) if Instant::now() < deadline => {
                    tracing::warn!("claiming {} axes: {e}; reading again", pending.len());
                    tokio::time::sleep(POLL).await;
                    continue;
                }
                Err(e) => return Err(e),
            };
            let late = Instant::now() >= deadline;
            let mut done = Vec::new();
            for (axis, claim) in pending.iter_mut() {
                let others = view.get(axis).cloned().unwrap_or_default();
                let owner = match decide(&self.name, &others, claim.is_some()) {
                    Step::Win => {
                        let claim = claim.take().expect("a winning claim is declared");
                        out.push(Claimed::Won(Won {
                            axis: axis.clone(),
                            claim: Some(claim),
                            state: self.state.clone(),
                        }));
                        done.push(axis.clone());
                        continue;
                    }
                    Step::Refuse { owner } => owner,
                    Step::Yield { to } => {
                        if let Some(token) = claim.take() {
                            undeclare(token, axis).await;
                        }
                        if !late {
                            continue;
                        }
                        to
                    }
                    Step::Reclaim => {
                        *claim = Some(self.declare_claim(axis).await?);
                        continue;
                    }
                    Step::Wait { for_ } if !late => {
                        tracing::debug!(axis, other = for_, "claim contested; waiting");
                        continue;
                    }
                    Step::Wait { for_ } => for_,
                };
                if let Some(token) = claim.take() {
                    undeclare(token, axis).await;
                }
                out.push(Claimed::Refused {
                    axis: axis.clone(),
                    owner,
                    serving: true,
                });
                done.push(axis.clone());
            }
            for axis in done {
                pending.remove(&axis);
            }
            if !pending.is_empty() {
                tokio::time::sleep(POLL).await;
            }
        }
        Ok(out)
    }

    /// Declares the owner token of an axis this server now serves and withdraws its claim.
    pub async fn own(&self, mut won: Won) -> Result<(), Error> {
        // The session id lets a plant check that a reply comes from the owner.
        let session = self.session.zid().to_string();
        let key = self.keys.owner_token_at(&won.axis, &self.name, &session);
        let token = self
            .session
            .liveliness()
            .declare_token(&key)
            .await
            .map_err(|e| zenoh_err(&format!("declare {key}"), e))?;
        if let Some(claim) = won.claim.take() {
            undeclare(claim, &won.axis).await;
        }
        let forget = {
            let mut state = self.lock();
            state.tokens.insert(won.axis.clone(), token);
            state.last_owner.remove(&won.axis).is_some()
                | state.unknown_owner.remove(&won.axis).is_some()
        };
        if forget {
            remember(self.committer().as_ref(), &won.axis, None).await;
        }
        Ok(())
    }

    /// Hands `axis` over to server `to` (module docs), on a server other than `to`: `to` is
    /// remembered as its owner, and this server's own token for it withdrawn (the caller has
    /// stopped serving it). Returns whether this server was serving it.
    pub async fn hand_over(&self, axis: &str, to: &str) -> bool {
        let token = {
            let mut state = self.lock();
            state.last_owner.insert(axis.to_string(), to.to_string());
            state.unknown_owner.remove(axis);
            if let Some(refusal) = state.refused.get_mut(axis) {
                *refusal = (to.to_string(), false);
            }
            if state.refused.contains_key(axis) {
                None
            } else {
                state.tokens.remove(axis)
            }
        };
        remember(self.committer().as_ref(), axis, Some(to.to_string())).await;
        let served = token.is_some();
        if let Some(token) = token {
            undeclare(token, axis).await;
        }
        served
    }

    /// On server `to` of a handover: forgets whom `axis` was left to, withdraws the refused
    /// token, and waits up to one link timeout for every other server's owner token of the
    /// axis to go. Returns the server still serving it, if one is.
    pub async fn take_over(&self, axis: &str) -> Result<Option<String>, Error> {
        let (token, forgotten) = {
            let mut state = self.lock();
            let forgotten = state.last_owner.remove(axis).is_some()
                | state.unknown_owner.remove(axis).is_some();
            let token = state
                .refused
                .remove(axis)
                .and_then(|_| state.tokens.remove(axis));
            (token, forgotten)
        };
        if let Some(token) = token {
            undeclare(token, axis).await;
        }
        if forgotten {
            remember(self.committer().as_ref(), axis, None).await;
        }
        let deadline = Instant::now() + self.timeout;
        loop {
            let others = self.read().await?.remove(axis).unwrap_or_default();
            match others.owners.into_iter().next() {
                None => return Ok(None),
                Some(owner) if Instant::now() >= deadline => return Ok(Some(owner)),
                Some(_) => tokio::time::sleep(POLL).await,
            }
        }
    }

    /// Whether this server is the one to create an axis a `CreateAxis` names no server for:
    /// the one whose name sorts first among the servers visible now.
    pub async fn creates_unnamed(&self) -> Result<bool, Error> {
        let keys = self.tokens(&self.keys.server_tokens()).await?;
        let first = keys
            .iter()
            .filter_map(|k| self.keys.server_of(k))
            .chain(std::iter::once(self.name.as_str()))
            .min()
            .map(str::to_string);
        Ok(first.as_deref() == Some(self.name.as_str()))
    }

    /// Undeclares the owner token of an axis this server no longer serves (removed).
    pub async fn disown(&self, axis: &str) {
        let token = self.lock().tokens.remove(axis);
        if let Some(token) = token {
            undeclare(token, axis).await;
        }
    }

    /// Undeclares every owner and refused token, first thing at shutdown: from then on a
    /// query this server leaves unanswered reads as a server that is down, not a denial.
    pub async fn release(&self) {
        let tokens: Vec<_> = self.lock().tokens.drain().collect();
        for (axis, token) in tokens {
            undeclare(token, &axis).await;
        }
    }

    /// Stops following the tokens and storing what is seen: first thing at shutdown, after
    /// [`Owners::release`], so that the committer can finish.
    pub fn stop(&self) {
        self.watch.abort();
        lock(&self.committer).take();
    }

    fn committer(&self) -> Option<Committer> {
        lock(&self.committer).clone()
    }

    async fn declare_claim(&self, axis: &str) -> Result<LivelinessToken, Error> {
        let key = self.keys.claim_token(axis, &self.name);
        self.session
            .liveliness()
            .declare_token(&key)
            .await
            .map_err(|e| zenoh_err(&format!("declare {key}"), e))
    }

    /// Leaves an axis of this server's file or store to `owner`, which serves it or is
    /// remembered as serving it (an empty `owner`: a damaged record says nobody knows who):
    /// logged as an error naming the owner, and shown by the refused token.
    pub async fn refuse(&self, axis: &str, owner: &str, serving: bool) -> Result<(), Error> {
        let unknown = self.lock().unknown_owner.get(axis).cloned();
        let me = &self.name;
        let handover = format!("`ilc-client axis handover --axis {axis} --to {me}`");
        match (serving, unknown) {
            (true, _) => tracing::error!(
                axis,
                owner,
                "refusing axis {axis:?}: server {owner:?} serves it; this server leaves it \
                 untouched in its store (stop {owner:?} and run {handover} to serve it here)"
            ),
            (false, Some(why)) if owner.is_empty() => tracing::error!(
                axis,
                "refusing axis {axis:?}: the record of who serves it is damaged ({why}); this \
                 server leaves it untouched in its store (run {handover} to serve it here)"
            ),
            (false, _) => tracing::error!(
                axis,
                owner,
                "refusing axis {axis:?}: server {owner:?} served it and has not been seen to \
                 release it (it is down, or still starting); this server leaves it untouched \
                 in its store (run {handover} to serve it here)"
            ),
        }
        let key = self.keys.refused_token(axis, &self.name);
        let token = self
            .session
            .liveliness()
            .declare_token(&key)
            .await
            .map_err(|e| zenoh_err(&format!("declare {key}"), e))?;
        let mut state = self.lock();
        state
            .refused
            .insert(axis.to_string(), (owner.to_string(), serving));
        state.tokens.insert(axis.to_string(), token);
        Ok(())
    }

    /// Every other server's owner and claim tokens now, by axis.
    async fn read(&self) -> Result<HashMap<String, Others>, Error> {
        let mut view: HashMap<String, Others> = HashMap::new();
        for key in self.tokens(&self.keys.ownership_tokens()).await? {
            let Some(t) = self.keys.ownership_of(&key) else {
                continue;
            };
            if t.server == self.name {
                continue;
            }
            let entry = view.entry(t.axis.to_string()).or_default();
            match t.kind {
                Ownership::Owner => entry.owners.insert(t.server.to_string()),
                Ownership::Claim => entry.claims.insert(t.server.to_string()),
                Ownership::Refused => false,
            };
        }
        Ok(view)
    }

    /// The keys of the liveliness tokens matching `key_expr`, once the query completes.
    ///
    /// A read that did not complete is an error, never a shorter list: Zenoh ends a query
    /// that timed out with a "Timeout" error reply after the replies that did come, and a
    /// claim that took such a partial view for the whole could win an axis another server
    /// serves.
    async fn tokens(&self, key_expr: &str) -> Result<Vec<String>, Error> {
        let read = ilc_link::tokens::read(&self.session, key_expr, self.timeout).await?;
        match read.unfinished {
            None => Ok(read.keys),
            Some(reason) => Err(Error::TokensUnread {
                key: key_expr.to_string(),
                reason,
            }),
        }
    }

    /// Waits up to [`NAME_WAIT`] for another server of this name to go.
    async fn wait_for_name(&self) -> Result<(), Error> {
        let key = self.keys.server_token(&self.name);
        let deadline = Instant::now() + NAME_WAIT;
        let mut warned = false;
        loop {
            match self.tokens(&key).await {
                Ok(keys) if keys.is_empty() => return Ok(()),
                Ok(_) => {}
                // Not known to be gone: read again until the deadline.
                Err(e @ Error::TokensUnread { .. }) if Instant::now() < deadline => {
                    tracing::warn!("checking this server's name: {e}; reading again");
                }
                Err(e) => return Err(e),
            }
            if Instant::now() >= deadline {
                return Err(Error::NameTaken {
                    name: self.name.clone(),
                    namespace: self.keys.namespace().to_string(),
                });
            }
            if !warned {
                tracing::warn!(
                    name = self.name,
                    "a server of this name is visible; waiting up to {NAME_WAIT:?} for it to \
                     go (the lease of one that crashed)"
                );
                warned = true;
            }
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        lock(&self.state)
    }
}

/// `None` for a read of the tokens that did not complete, with a warning; other errors stay.
fn nothing_released<T>(e: Error) -> Result<Option<T>, Error> {
    match e {
        Error::TokensUnread { .. } => {
            tracing::warn!("{e}: the axes remembered as other servers' stay theirs");
            Ok(None)
        }
        e => Err(e),
    }
}

/// One owner-token change seen by the watcher; returns the (axis, server) to store when it
/// shows an owner not remembered yet.
fn follow(
    keys: &Keys,
    me: &str,
    state: &Mutex<State>,
    key: &str,
    put: bool,
) -> Option<(String, String)> {
    let t = keys.ownership_of(key)?;
    if t.kind != Ownership::Owner || t.server == me {
        return None;
    }
    let mut state = lock(state);
    let owners = state.owners.entry(t.axis.to_string()).or_default();
    if !put {
        owners.remove(t.server);
        return None;
    }
    owners.insert(t.server.to_string());
    state.unknown_owner.remove(t.axis);
    let before = state
        .last_owner
        .insert(t.axis.to_string(), t.server.to_string());
    let new =
        (before.as_deref() != Some(t.server)).then(|| (t.axis.to_string(), t.server.to_string()));
    if state.tokens.contains_key(t.axis) && !state.refused.contains_key(t.axis) {
        // Only servers that could not see each other when they claimed (a network split,
        // or different routers) get here.
        tracing::error!(
            axis = t.axis,
            other = t.server,
            "server {:?} serves axis {:?} too: two servers answer its plant; stop one of them",
            t.server,
            t.axis
        );
    }
    new
}

/// Stores `server` as the one serving `axis` (`None`: forgets it); a failure is logged, and the
/// memory stays in RAM until the next restart.
async fn remember(committer: Option<&Committer>, axis: &str, server: Option<String>) {
    let Some(committer) = committer else {
        return;
    };
    let write = Write::Owner {
        axis: axis.to_string(),
        server: server.clone(),
    };
    if let Err(e) = committer.commit(vec![write]).await {
        tracing::error!(
            axis,
            ?server,
            "cannot store who serves axis {axis:?}; after a restart this server may not \
             remember it: {e}"
        );
    }
}

fn lock<T>(state: &Mutex<T>) -> MutexGuard<'_, T> {
    // Plain maps, tokens and handles: a panic elsewhere cannot leave them inconsistent.
    state.lock().unwrap_or_else(|p| p.into_inner())
}

async fn undeclare(token: LivelinessToken, axis: &str) {
    if let Err(e) = token.undeclare().await {
        tracing::warn!(axis, "undeclaring an ownership token: {e}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ilc_link::{Link, LinkConfig, Mode};

    fn others(owners: &[&str], claims: &[&str]) -> Others {
        Others {
            owners: owners.iter().map(|s| s.to_string()).collect(),
            claims: claims.iter().map(|s| s.to_string()).collect(),
        }
    }

    #[test]
    fn an_owner_beats_every_claim_whatever_its_name() {
        for claimed in [true, false] {
            assert_eq!(
                decide("a", &others(&["z"], &["b"]), claimed),
                Step::Refuse { owner: "z".into() }
            );
        }
    }

    #[test]
    fn of_two_claims_the_name_that_sorts_first_goes_on() {
        assert_eq!(
            decide("b", &others(&[], &["a", "c"]), true),
            Step::Yield { to: "a".into() }
        );
        assert_eq!(
            decide("a", &others(&[], &["b"]), true),
            Step::Wait { for_: "b".into() }
        );
        assert_eq!(
            decide("b", &others(&[], &["a"]), false),
            Step::Yield { to: "a".into() }
        );
    }

    #[test]
    fn a_withdrawn_claim_is_made_again_and_an_uncontested_one_wins() {
        assert_eq!(decide("b", &Others::default(), false), Step::Reclaim);
        assert_eq!(decide("b", &others(&[], &["c"]), false), Step::Reclaim);
        assert_eq!(decide("b", &Others::default(), true), Step::Win);
    }

    #[test]
    fn the_watcher_remembers_an_owner_that_went_and_ignores_itself() {
        let keys = Keys::default();
        let state = Mutex::new(State::default());
        let seen = |key: String, put| follow(&keys, "me", &state, &key, put);
        assert_eq!(
            seen(keys.owner_token("x", "b"), true),
            Some(("x".into(), "b".into()))
        );
        assert_eq!(seen(keys.owner_token("y", "me"), true), None);
        assert_eq!(seen(keys.claim_token("z", "b"), true), None);
        assert_eq!(seen(keys.owner_token("x", "b"), false), None);
        // Seen again: already remembered, nothing to store.
        assert_eq!(seen(keys.owner_token("x", "b"), true), None);
        seen(keys.owner_token("x", "b"), false);
        let state = lock(&state);
        assert!(state.owners["x"].is_empty());
        assert_eq!(state.last_owner.get("x").map(String::as_str), Some("b"));
        assert!(!state.owners.contains_key("y") && !state.last_owner.contains_key("y"));
        assert!(!state.owners.contains_key("z"));
    }

    async fn router() -> Link {
        let config = LinkConfig {
            mode: Mode::Router,
            ..LinkConfig::listener("tcp/127.0.0.1:0")
        };
        Link::open(config).await.unwrap()
    }

    async fn server(router: &Link, name: &str) -> (Link, Arc<Owners>) {
        let link = Link::open(LinkConfig::client(router.locators()[0].clone()))
            .await
            .unwrap();
        let owners = Owners::start(
            link.session(),
            link.keys(),
            name,
            Duration::from_secs(3),
            Vec::new(),
            None,
        )
        .await
        .unwrap();
        (link, owners)
    }

    /// Claims `axis` after `delay`, and owns it at once if won; the owner's name either way.
    async fn claim_after(owners: &Owners, axis: &str, delay: Duration) -> String {
        tokio::time::sleep(delay).await;
        let claimed = owners.claim(&[axis.to_string()]).await.unwrap();
        match claimed.into_iter().next().unwrap() {
            Claimed::Won(won) => {
                owners.own(won).await.unwrap();
                owners.name().to_string()
            }
            Claimed::Refused { owner, .. } => owner,
        }
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn servers_claiming_within_the_settle_time_leave_the_axis_to_the_first_name() {
        let r = router().await;
        let (_la, a) = server(&r, "shard-a").await;
        let (_lb, b) = server(&r, "shard-b").await;
        // shard-b a little earlier each time, up to well within SETTLE.
        for (i, ahead_ms) in [0u64, 0, 40, 120].into_iter().enumerate() {
            let axis = format!("x{i}");
            let (by_a, by_b) = tokio::join!(
                claim_after(&a, &axis, Duration::from_millis(ahead_ms)),
                claim_after(&b, &axis, Duration::ZERO)
            );
            assert_eq!(
                (by_a.as_str(), by_b.as_str()),
                ("shard-a", "shard-a"),
                "{axis}"
            );
            assert!(!a.defers(&axis) && a.lock().tokens.contains_key(&axis));
            assert!(b.defers(&axis), "{axis}");
        }
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn a_claim_well_after_another_leaves_the_axis_to_the_first_claimant() {
        let r = router().await;
        let (_la, a) = server(&r, "shard-a").await;
        let (_lb, b) = server(&r, "shard-b").await;
        let late = SETTLE * 3;
        let (by_a, by_b) = tokio::join!(
            claim_after(&a, "x", late),
            claim_after(&b, "x", Duration::ZERO)
        );
        assert_eq!((by_a.as_str(), by_b.as_str()), ("shard-b", "shard-b"));
        // Several axes at once, some taken: each ends on its own.
        let (_lc, c) = server(&r, "shard-c").await;
        let claimed = c
            .claim(&["x".to_string(), "fresh".to_string()])
            .await
            .unwrap();
        let ends: Vec<String> = claimed
            .into_iter()
            .map(|c| match c {
                Claimed::Won(won) => format!("won {}", won.axis),
                Claimed::Refused { axis, owner, .. } => format!("{axis} refused for {owner}"),
            })
            .collect();
        assert_eq!(ends, ["won fresh", "x refused for shard-b"]);
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn a_read_of_the_tokens_that_times_out_wins_nothing() {
        // With no time to wait, Zenoh ends the liveliness query with a "Timeout" error reply,
        // usually before the router's answer: a claim that took the replies before it for the
        // whole view would see nobody and win an axis another server serves.
        let r = router().await;
        let (_lb, b) = server(&r, "shard-b").await;
        assert_eq!(claim_after(&b, "x", Duration::ZERO).await, "shard-b");
        let (_la, mut a) = server(&r, "shard-a").await;
        Arc::get_mut(&mut a).expect("one handle").timeout = Duration::ZERO;
        for _ in 0..5 {
            match a.claim(&["x".to_string()]).await {
                Err(Error::TokensUnread { reason, .. }) => assert!(!reason.is_empty()),
                Ok(claimed) => match claimed.as_slice() {
                    [Claimed::Refused { owner, .. }] => assert_eq!(owner, "shard-b"),
                    _ => panic!("won an axis another server serves"),
                },
                Err(e) => panic!("{e}"),
            }
            assert!(a.defers("x"));
        }
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn a_second_server_of_one_name_is_refused() {
        let r = router().await;
        let (la, _a) = server(&r, "twin").await;
        let _token = la
            .session()
            .liveliness()
            .declare_token(la.keys().server_token("twin"))
            .await
            .unwrap();
        let link = Link::open(LinkConfig::client(r.locators()[0].clone()))
            .await
            .unwrap();
        let started = Instant::now();
        let second = Owners::start(
            link.session(),
            link.keys(),
            "twin",
            Duration::from_secs(3),
            Vec::new(),
            None,
        );
        let err = match second.await {
            Ok(_) => panic!("a second server named twin started"),
            Err(e) => e,
        };
        assert!(matches!(err, Error::NameTaken { .. }), "{err}");
        assert!(err.to_string().contains("\"twin\""), "{err}");
        assert!(
            started.elapsed() >= NAME_WAIT,
            "gave up before a lease could pass"
        );
    }
}

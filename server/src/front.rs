//! The Zenoh front: queryables on the trial, status, history, export and admin keys. Each
//! query is checked (size, then decoding) and routed by the axis id in its key, so a slow axis
//! or a broken plant never holds up anyone else. Trial-key queries go from Zenoh's callback
//! straight into their axis's queue (see [`crate::axis_task`]); the others are answered each
//! in a task of its own.
//!
//! Every server of a namespace declares the same wildcard queryables, so each query reaches
//! them all. A server answers for the axes it serves, says nothing about the axes it leaves
//! to another ([`Registry::defers`]), and answers `unknown-axis` for the rest. A `CreateAxis`
//! is handled by the server its selector names (`<ns>/admin?server=<name>`), or without one
//! by the server whose name sorts first.

use std::sync::Arc;

use ilc_proto::codec::Version;
use ilc_proto::{
    codec, AxisDefinition, ErrorReply, History, Keys, Message, ProtoError, Runs, StatusRequest,
    MAX_MESSAGE_BYTES,
};
use tokio::sync::watch;
use tokio::task::{JoinHandle, JoinSet};
use zenoh::bytes::ZBytes;
use zenoh::query::Query;

use crate::registry::Registry;
use crate::Error;

#[derive(Debug, Clone, Copy)]
enum Leaf {
    Status,
    History,
    Export,
    Admin,
}

/// Declares the queryables and serves them until `stop` turns true; then undeclares them and
/// waits for the queries in flight.
pub async fn start(
    session: &zenoh::Session,
    registry: Arc<Registry>,
    stop: watch::Receiver<bool>,
) -> Result<Vec<JoinHandle<()>>, Error> {
    let keys = registry.shared.keys.clone();
    let mut loops = vec![trial_route(session, registry.clone(), stop.clone()).await?];
    let routes = [
        (Leaf::Status, keys.status_all()),
        (Leaf::History, keys.history("*")),
        (Leaf::Export, keys.export("*")),
        (Leaf::Admin, keys.admin()),
    ];
    for (leaf, key) in routes {
        // Queries still on their way when the loop stops at shutdown are dropped without
        // zenoh's "sending on a closed channel" error; zenoh still ends them for their peers.
        let queryable = session
            .declare_queryable(&key)
            .with(ilc_link::QuietFifo)
            .await
            .map_err(|e| declare_error(&key, e))?;
        let registry = registry.clone();
        let mut stop = stop.clone();
        loops.push(tokio::spawn(async move {
            let mut in_flight = JoinSet::new();
            loop {
                tokio::select! {
                    query = queryable.recv_async() => match query {
                        Ok(query) => {
                            in_flight.spawn(answer(registry.clone(), leaf, query));
                        }
                        Err(_) => break,
                    },
                    _ = stop.wait_for(|s| *s) => break,
                    Some(_) = in_flight.join_next(), if !in_flight.is_empty() => {}
                }
            }
            if let Err(e) = queryable.undeclare().await {
                tracing::warn!("undeclaring {key}: {e}");
            }
            while in_flight.join_next().await.is_some() {}
        }));
    }
    Ok(loops)
}

/// The trial key, served from Zenoh's callback: decode, route, queue; nothing waits here.
async fn trial_route(
    session: &zenoh::Session,
    registry: Arc<Registry>,
    mut stop: watch::Receiver<bool>,
) -> Result<JoinHandle<()>, Error> {
    let key = registry.shared.keys.trial("*");
    let rt = tokio::runtime::Handle::current();
    let queryable = session
        .declare_queryable(&key)
        .callback(move |query| queue_trial(&registry, query, &rt))
        .await
        .map_err(|e| declare_error(&key, e))?;
    Ok(tokio::spawn(async move {
        let _ = stop.wait_for(|s| *s).await;
        // Undeclaring drops the callback; queued queries are answered by their axis tasks.
        if let Err(e) = queryable.undeclare().await {
            tracing::warn!("undeclaring {key}: {e}");
        }
    }))
}

/// Routes one trial-key query into its axis's queue, or refuses it from a task of its own.
fn queue_trial(registry: &Registry, mut query: Query, rt: &tokio::runtime::Handle) {
    let keys = &registry.shared.keys;
    let key = query.key_expr().as_str().to_string();
    if keys.axis_of(&key).is_some_and(|axis| registry.defers(axis)) {
        // Ended unanswered, off Zenoh's thread: the other server's reply is the only one.
        crate::replies::end(rt, query);
        return;
    }
    let (msg, version) = match decode(&query) {
        Ok(decoded) => decoded,
        Err(e) => return refuse(Error::Proto(e), query, Version::Current, rt),
    };
    // The decoded message owns its samples. The payload is a slice of the 64 KiB buffer Zenoh
    // received it in, which a queued query would otherwise keep until its trial is answered:
    // with 1000 plants in flight that was the larger part of the server's memory.
    if let Some(payload) = query.payload_mut() {
        *payload = ZBytes::default();
    }
    let routed = match msg {
        Message::TrialReport(report) => concrete_axis(keys, &key, &report.axis)
            .and_then(|axis| registry.get(axis))
            .map(|handle| (handle, Ok(report))),
        Message::InputRequest(r) => concrete_axis(keys, &key, &r.axis)
            .and_then(|axis| registry.get(axis))
            .map(|handle| (handle, Err(r.task))),
        msg => Err(Error::Unexpected(format!(
            "a {} does not belong on the trial key {key}",
            msg.name()
        ))),
    };
    match routed {
        Ok((handle, Ok(report))) => handle.queue_trial(report, query, version, rt),
        Ok((handle, Err(task))) => handle.queue_input(task, query, version, rt),
        Err(e) => refuse(e, query, version, rt),
    }
}

/// Answers `query` with `e`, in the version it came in.
fn refuse(e: Error, query: Query, version: Version, rt: &tokio::runtime::Handle) {
    tracing::debug!(key = %query.key_expr(), "refused: {e}");
    let reply = Message::from(ErrorReply::from(&e));
    match codec::encode_as(reply, version) {
        Ok(bytes) => {
            crate::replies::answer(rt, query, bytes);
        }
        Err(e) => {
            tracing::error!("cannot encode the reply: {e}");
            crate::replies::end(rt, query);
        }
    }
}

fn declare_error(key: &str, e: impl std::fmt::Display) -> Error {
    Error::Link(ilc_link::Error::Zenoh {
        what: format!("declare queryable {key}"),
        reason: e.to_string(),
    })
}

async fn answer(registry: Arc<Registry>, leaf: Leaf, query: Query) {
    let key = query.key_expr().as_str().to_string();
    let keys = &registry.shared.keys;
    let rt = tokio::runtime::Handle::current();
    if keys.axis_of(&key).is_some_and(|axis| registry.defers(axis)) {
        let _ = crate::replies::end(&rt, query).await;
        return;
    }
    let target = query
        .parameters()
        .get(ilc_proto::keys::SERVER_PARAMETER)
        .map(str::to_string);
    let (replies, version) = match decode(&query) {
        Ok((msg, version)) => (
            route(&registry, leaf, &key, target.as_deref(), msg).await,
            version,
        ),
        Err(e) => (Err(Error::Proto(e)), Version::Current),
    };
    let replies = replies.unwrap_or_else(|e| {
        tracing::debug!(key, "refused: {e}");
        vec![(key.clone(), ErrorReply::from(&e).into())]
    });
    let mut encoded = Vec::with_capacity(replies.len());
    for (reply_key, msg) in replies {
        match codec::encode_as(msg, version) {
            Ok(bytes) => encoded.push((reply_key, bytes)),
            Err(e) => tracing::error!(key, "cannot encode the reply: {e}"),
        }
    }
    // Waited for (off the workers), so that shutdown answers the queries in flight.
    if let Err(e) = crate::replies::send(&rt, query, encoded).await {
        tracing::error!(key, "replying panicked: {e}");
    }
}

/// The payload's size is checked before a single byte is decoded. A peer of the previous
/// protocol is read as well, and answered in its version (README.md, "Upgrading").
fn decode(query: &Query) -> Result<(Message, Version), ProtoError> {
    let Some(payload) = query.payload() else {
        return Err(ProtoError::Malformed("query carries no payload".into()));
    };
    if payload.len() > MAX_MESSAGE_BYTES {
        return Err(ProtoError::Oversize {
            len: payload.len(),
            max: MAX_MESSAGE_BYTES,
        });
    }
    codec::decode_any(&payload.to_bytes())
}

/// The replies to send; none where this server leaves the axis to another.
type Replies = Vec<(String, Message)>;

async fn route(
    registry: &Registry,
    leaf: Leaf,
    key: &str,
    target: Option<&str>,
    msg: Message,
) -> Result<Replies, Error> {
    let keys = &registry.shared.keys;
    let one = |m: Message| Ok(vec![(key.to_string(), m)]);
    let admin_axis = match &msg {
        Message::ResetAxis(r) => Some(r.axis.as_str()),
        Message::HoldAxis(r) => Some(r.axis.as_str()),
        Message::ResumeAxis(r) => Some(r.axis.as_str()),
        Message::SetLimits(r) => Some(r.axis.as_str()),
        Message::RemoveAxis(r) => Some(r.axis.as_str()),
        Message::AddTask(r) => Some(r.axis.as_str()),
        Message::RemoveTask(r) => Some(r.axis.as_str()),
        _ => None,
    };
    if admin_axis.is_some_and(|axis| registry.defers(axis)) {
        return Ok(Vec::new());
    }
    match (leaf, msg) {
        (Leaf::Export, Message::ExportRequest(r)) => {
            let axis = concrete_axis(keys, key, &r.axis)?;
            one(registry.get(axis)?.task_input(r.task).await?.into())
        }
        (Leaf::History, Message::HistoryRequest(r)) => {
            let axis = concrete_axis(keys, key, &r.axis)?.to_string();
            let records = registry.history(r).await?;
            one(History { axis, records }.into())
        }
        (Leaf::Status, Message::StatusRequest(r)) => status(registry, key, r).await,
        (Leaf::Status, Message::ConfigRequest(r)) => {
            let axis = concrete_axis(keys, key, &r.axis)?;
            let config = registry.get(axis)?.definition(r.task).await?;
            one(AxisDefinition { config }.into())
        }
        (Leaf::History, Message::SignalsRequest(r)) => {
            concrete_axis(keys, key, &r.axis)?;
            one(registry.signals(r).await?.into())
        }
        (Leaf::Admin, Message::CreateAxis(config)) => {
            if !creates(registry, target, &config.id).await? {
                return Ok(Vec::new());
            }
            one(registry.create(config, None).await?.into())
        }
        (Leaf::Admin, Message::CreateAxisWithInput(c)) => {
            if !creates(registry, target, &c.config.id).await? {
                return Ok(Vec::new());
            }
            one(registry
                .create(c.config, Some(c.initial_input))
                .await?
                .into())
        }
        (Leaf::Status, Message::FrfRequest(r)) => {
            let axis = concrete_axis(keys, key, &r.axis)?;
            one(registry.get(axis)?.plant_estimate().await?.into())
        }
        (Leaf::History, Message::RunsRequest(r)) => {
            let axis = concrete_axis(keys, key, &r.axis)?.to_string();
            let runs = registry.runs(axis.clone()).await?;
            one(Runs { axis, runs }.into())
        }
        (Leaf::Admin, Message::ResetAxis(r)) => one(registry.get(&r.axis)?.reset().await?.into()),
        (Leaf::Admin, Message::HoldAxis(r)) => one(registry.get(&r.axis)?.hold().await?.into()),
        (Leaf::Admin, Message::ResumeAxis(r)) => one(registry.get(&r.axis)?.resume().await?.into()),
        (Leaf::Admin, Message::SetLimits(r)) => {
            let handle = registry.get(&r.axis)?;
            one(handle.set_limits(r.limits, r.guard).await?.into())
        }
        (Leaf::Admin, Message::AddTask(r)) => {
            let handle = registry.get(&r.axis)?;
            one(handle.add_task(r.name, r.reference).await?.into())
        }
        (Leaf::Admin, Message::RemoveTask(r)) => {
            one(registry.get(&r.axis)?.remove_task(r.name).await?.into())
        }
        (Leaf::Admin, Message::RemoveAxis(r)) => {
            let runs = registry.remove(&r.axis).await?;
            one(Runs { axis: r.axis, runs }.into())
        }
        // Every server acts on a handover; only its `to` server answers.
        (Leaf::Admin, Message::HandoverAxis(r)) => match registry.handover(r).await? {
            Some(status) => one(status.into()),
            None => Ok(Vec::new()),
        },
        (leaf, msg) => Err(Error::Unexpected(format!(
            "a {} does not belong on the {leaf:?} key {key}",
            msg.name()
        ))),
    }
}

/// Whether this server handles a `CreateAxis` of `axis`: the one `target` names, or with no
/// name the one serving it already (to answer `axis-exists`), else, unless another server
/// serves it, the one whose name sorts first.
async fn creates(registry: &Registry, target: Option<&str>, axis: &str) -> Result<bool, Error> {
    match target {
        Some(name) => Ok(name == registry.owners.name()),
        None if registry.get(axis).is_ok() => Ok(true),
        None if registry.defers(axis) => Ok(false),
        None => registry.owners.creates_unnamed().await,
    }
}

/// The axis a per-axis key names, which must be the one the message names.
fn concrete_axis<'a>(keys: &Keys, key: &str, named: &'a str) -> Result<&'a str, Error> {
    match keys.axis_of(key) {
        Some(id) if id == named => Ok(named),
        Some(id) => Err(Error::Unexpected(format!(
            "message names axis {named:?} but was sent to the key of axis {id:?}"
        ))),
        None => Err(Error::Unexpected(format!(
            "{key} is not the key of a single axis"
        ))),
    }
}

/// One axis (a concrete key, or `axis` set), or every axis on the wildcard key with
/// `axis = None`; each reply on that axis's own status key.
async fn status(registry: &Registry, key: &str, r: StatusRequest) -> Result<Replies, Error> {
    let keys = &registry.shared.keys;
    let every = keys.axis_of(key).is_none() && r.axis.is_none();
    let targets = match (keys.axis_of(key), r.axis) {
        (Some(id), Some(named)) if id != named => {
            return Err(Error::Unexpected(format!(
                "request names axis {named:?} but was sent to the key of axis {id:?}"
            )))
        }
        (Some(id), _) => vec![id.to_string()],
        (None, Some(named)) if registry.defers(&named) => return Ok(Vec::new()),
        (None, Some(named)) => vec![named],
        (None, None) => registry.ids(),
    };
    let mut replies = Vec::with_capacity(targets.len());
    for id in targets {
        match registry.status(&id).await {
            Ok(status) => replies.push((keys.status(&id), status.into())),
            // Handed over since the list was taken.
            Err(Error::UnknownAxis(_)) if every => {}
            Err(e) => return Err(e),
        }
    }
    Ok(replies)
}

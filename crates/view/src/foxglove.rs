//! The live scene over the Foxglove WebSocket protocol (`view --foxglove`):
//! Foxglove connects (Open connection → Foxglove WebSocket) and draws the
//! consensus of every fusion node as a recording's scene draws it
//! (`labelfuse_record::scene`), as the network runs.
//!
//! The protocol's subset a viewer needs (`foxglove.websocket.v1`): on
//! connecting the server sends `serverInfo` and `advertise` (one channel per
//! fusion node, JSON with its schema), the client `subscribe`s to channels
//! by id and `unsubscribe`s, and each message goes to every subscription of
//! its channel as a binary frame: opcode 1, the subscription id (u32) and
//! the receive time (ns, u64), little-endian, then the JSON. Read-only like
//! the page: a client can only subscribe; anything else it sends is
//! ignored, and a slow client skips messages rather than holding the view.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use serde_json::json;
use tokio::sync::broadcast;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::{HeaderValue, StatusCode, header};

use crate::live::{SceneHub, SceneMessage};
use crate::server::ServeError;

/// The WebSocket subprotocol Foxglove asks for.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// The default address of `--foxglove-listen`, Foxglove's own default.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// Clients at once; past this a connection is closed at once.
const CLIENTS: usize = 16;

/// Each consensus's scene channel ([`Network::outputs`]), as a recording
/// names it: the topic of its service plus `/scene`, id its index in the
/// outputs plus 1.
///
/// [`Network::outputs`]: labelfuse_daemon::network::Network::outputs
pub fn channels(net: &labelfuse_daemon::network::Network) -> Vec<Channel> {
    net.outputs()
        .iter()
        .enumerate()
        .map(|(i, o)| Channel {
            id: i as u32 + 1,
            topic: labelfuse_record::recorder::scene_topic(&o.service),
        })
        .collect()
}

/// A channel the server advertises.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Channel {
    pub id: u32,
    pub topic: String,
}

/// The `serverInfo` message.
pub fn server_info(name: &str) -> String {
    json!({
        "op": "serverInfo",
        "name": format!("labelfuse view · {name}"),
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": {},
        "sessionId": format!("{}", std::process::id()),
    })
    .to_string()
}

/// The `advertise` message of `channels`, each a `foxglove.SceneUpdate` in
/// JSON with its schema.
pub fn advertise(channels: &[Channel]) -> String {
    let (name, schema) = labelfuse_record::scene::SCHEMA;
    let list: Vec<_> = channels
        .iter()
        .map(|c| {
            json!({
                "id": c.id, "topic": c.topic, "encoding": "json",
                "schemaName": name, "schema": schema, "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    json!({ "op": "advertise", "channels": list }).to_string()
}

/// A message's binary frame for one subscription.
pub fn message_frame(subscription: u32, m: &SceneMessage) -> Vec<u8> {
    let mut out = Vec::with_capacity(13 + m.json.len());
    out.push(1);
    out.extend_from_slice(&subscription.to_le_bytes());
    out.extend_from_slice(&m.log_ns.to_le_bytes());
    out.extend_from_slice(&m.json);
    out
}

/// What a client asks.
#[derive(Debug, PartialEq, Eq)]
pub enum ClientOp {
    /// `(subscription id, channel id)` pairs.
    Subscribe(Vec<(u32, u32)>),
    Unsubscribe(Vec<u32>),
    /// Anything else: ignored (the view is read-only).
    Other,
}

/// Reads a client's text message; an error says what is wrong with it.
pub fn parse_client(text: &str) -> Result<ClientOp, String> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
    let id = |x: &serde_json::Value, key: &str| -> Result<u32, String> {
        x.get(key)
            .and_then(serde_json::Value::as_u64)
            .and_then(|n| u32::try_from(n).ok())
            .ok_or_else(|| format!("`{key}` is not a 32-bit id in {x}"))
    };
    let list = |key: &str| -> Result<Vec<serde_json::Value>, String> {
        v.get(key)
            .and_then(serde_json::Value::as_array)
            .cloned()
            .ok_or_else(|| format!("no `{key}` list"))
    };
    match v.get("op").and_then(serde_json::Value::as_str) {
        Some("subscribe") => list("subscriptions")?
            .iter()
            .map(|s| Ok((id(s, "id")?, id(s, "channelId")?)))
            .collect::<Result<_, String>>()
            .map(ClientOp::Subscribe),
        Some("unsubscribe") => list("subscriptionIds")?
            .iter()
            .map(|s| {
                s.as_u64()
                    .and_then(|n| u32::try_from(n).ok())
                    .ok_or_else(|| format!("{s} is not a subscription id"))
            })
            .collect::<Result<_, String>>()
            .map(ClientOp::Unsubscribe),
        _ => Ok(ClientOp::Other),
    }
}

/// Accepts the WebSocket handshake only for Foxglove's subprotocol, and
/// answers with it.
#[allow(clippy::result_large_err)] // tungstenite's callback type
fn choose_subprotocol(req: &Request, mut resp: Response) -> Result<Response, ErrorResponse> {
    let offered = req
        .headers()
        .get_all(header::SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if !offered {
        let mut refusal = ErrorResponse::new(Some(format!("expected the {SUBPROTOCOL} subprotocol")));
        *refusal.status_mut() = StatusCode::BAD_REQUEST;
        return Err(refusal);
    }
    resp.headers_mut()
        .insert(header::SEC_WEBSOCKET_PROTOCOL, HeaderValue::from_static(SUBPROTOCOL));
    Ok(resp)
}

/// One client, until it closes or the view stops.
async fn client(stream: tokio::net::TcpStream, hub: Arc<SceneHub>, hello: Arc<(String, String)>) {
    let Ok(ws) = tokio_tungstenite::accept_hdr_async(stream, choose_subprotocol).await else {
        return;
    };
    let (mut sink, mut source) = ws.split();
    let mut rx = hub.receiver();
    for text in [&hello.0, &hello.1] {
        if sink.send(Message::text(text.as_str())).await.is_err() {
            return;
        }
    }
    let mut subscriptions: BTreeMap<u32, u32> = BTreeMap::new();
    loop {
        tokio::select! {
            incoming = source.next() => match incoming {
                Some(Ok(Message::Text(text))) => match parse_client(text.as_str()) {
                    Ok(ClientOp::Subscribe(list)) => {
                        for (sub, channel) in list {
                            subscriptions.insert(sub, channel);
                            // A late subscriber sees the scene at once.
                            if let Some(m) = hub.latest(channel)
                                && sink.send(Message::binary(message_frame(sub, &m))).await.is_err()
                            {
                                return;
                            }
                        }
                    }
                    Ok(ClientOp::Unsubscribe(ids)) => {
                        for id in ids {
                            subscriptions.remove(&id);
                        }
                    }
                    Ok(ClientOp::Other) => {}
                    Err(e) => tracing::warn!(error = %e, "Foxglove client message ignored"),
                },
                Some(Ok(Message::Close(_)) | Err(_)) | None => return,
                Some(Ok(_)) => {}
            },
            scene = rx.recv() => match scene {
                Ok(m) => {
                    for (&sub, _) in subscriptions.iter().filter(|(_, c)| **c == m.channel) {
                        if sink.send(Message::binary(message_frame(sub, &m))).await.is_err() {
                            return;
                        }
                    }
                }
                // Behind: the next scenes replace the skipped ones.
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => return,
            },
        }
    }
}

/// Binds `addr` (a loopback address unless `allow_remote`), calls
/// `bound(address)`, and serves the Foxglove WebSocket protocol over `hub`
/// until `stop()` returns true (asked every 100 ms).
pub fn serve(
    addr: SocketAddr,
    allow_remote: bool,
    hub: Arc<SceneHub>,
    hello: (String, String),
    bound: impl FnOnce(SocketAddr),
    stop: impl Fn() -> bool,
) -> Result<(), ServeError> {
    let (runtime, listener) = crate::server::bind(addr, allow_remote)?;
    let hello = Arc::new(hello);
    runtime.block_on(async move {
        bound(listener.local_addr().map_err(ServeError::Server)?);
        let clients = Arc::new(tokio::sync::Semaphore::new(CLIENTS));
        let accepting = async {
            loop {
                match listener.accept().await {
                    Ok((stream, _)) => {
                        let Ok(permit) = Arc::clone(&clients).try_acquire_owned() else {
                            continue; // dropped: closed at once
                        };
                        let (hub, hello) = (Arc::clone(&hub), Arc::clone(&hello));
                        tokio::spawn(async move {
                            client(stream, hub, hello).await;
                            drop(permit);
                        });
                    }
                    Err(_) => tokio::time::sleep(Duration::from_millis(20)).await,
                }
            }
        };
        let stopped = async {
            while !stop() {
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        };
        tokio::select! {
            () = accepting => Ok(()),
            () = stopped => Ok(()),
        }
    })
}

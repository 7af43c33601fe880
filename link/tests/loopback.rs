//! Two links on loopback with scouting off: request/reply, no reply, dead endpoint.

use std::time::Duration;

use ilc_link::{Error, Link, LinkConfig, Unanswered};
use ilc_proto::{codec, ErrorCode, ErrorReply, InputRequest, Message, NextInput};

fn short(mut config: LinkConfig) -> LinkConfig {
    config.timeout = Duration::from_millis(500);
    config
}

/// A peer that answers InputRequest on `ilc/axis/*/trial` with a NextInput of its axis, and
/// anything else with an ErrorReply.
async fn responder() -> Link {
    let link = Link::open(short(LinkConfig::listener("tcp/127.0.0.1:0")))
        .await
        .unwrap();
    let queryable = link
        .session()
        .declare_queryable(link.keys().trial("*"))
        .await
        .unwrap();
    tokio::spawn(async move {
        while let Ok(query) = queryable.recv_async().await {
            let bytes = query.payload().map(|p| p.to_bytes().into_owned());
            let reply: Message = match bytes.as_deref().map(codec::decode) {
                Some(Ok(Message::InputRequest(r))) => NextInput {
                    axis: r.axis,
                    iteration: 7,
                    u: vec![1.5],
                    gain: None,
                    e_rms: None,
                    clamp: None,
                    held: None,
                }
                .into(),
                _ => ErrorReply {
                    code: ErrorCode::UnexpectedMessage,
                    message: "only InputRequest here".into(),
                }
                .into(),
            };
            let key = query.key_expr().clone();
            query
                .reply(key, codec::encode(&reply).unwrap())
                .await
                .unwrap();
        }
    });
    link
}

#[tokio::test(flavor = "multi_thread")]
async fn request_reaches_a_queryable_and_decodes_the_reply() {
    let server = responder().await;
    let endpoint = server.locators()[0].clone();
    assert!(!endpoint.ends_with(":0"), "{endpoint}");
    let client = Link::open(short(LinkConfig::client(endpoint)))
        .await
        .unwrap();

    let key = client.keys().trial("a1");
    let msg = Message::from(InputRequest {
        axis: "a1".into(),
        task: None,
    });
    match client.request(&key, &msg).await.unwrap() {
        Message::NextInput(n) => assert_eq!((n.axis.as_str(), n.iteration), ("a1", 7)),
        other => panic!("unexpected reply {other:?}"),
    }

    let wrong = Message::from(ilc_proto::ResetAxis { axis: "a1".into() });
    match client.request(&key, &wrong).await {
        Err(Error::Refused { code, message }) => {
            assert_eq!(code, ErrorCode::UnexpectedMessage);
            assert_eq!(message, "only InputRequest here");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }

    let all = client
        .request_all(&client.keys().trial("*"), &msg)
        .await
        .unwrap();
    assert_eq!(all.len(), 1);
    client.close().await.unwrap();
    server.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn a_query_closed_at_once_without_a_reply_is_denied_naming_the_key() {
    // Nothing serves the status key: the router closes the query at once, as access control
    // does with a query it refuses; with the axis's owner token visible, that is a denial.
    let server = responder().await;
    let _token = server
        .session()
        .liveliness()
        .declare_token(server.keys().owner_token("a1", "test"))
        .await
        .unwrap();
    let endpoint = server.locators()[0].clone();
    let client = Link::open(short(LinkConfig::client(endpoint.clone())))
        .await
        .unwrap();
    let key = client.keys().status("a1");
    let msg = Message::from(InputRequest {
        axis: "a1".into(),
        task: None,
    });
    match client.request(&key, &msg).await {
        Err(err @ Error::Denied { .. }) => {
            let Error::Denied {
                key: k, after_ms, ..
            } = &err
            else {
                unreachable!()
            };
            assert_eq!(k, &key);
            assert!(*after_ms < 250, "{err}");
            assert!(
                err.to_string().contains("denied by access control"),
                "{err}"
            );
        }
        other => panic!("expected Denied, got {other:?}"),
    }
    client.close().await.unwrap();
    server.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn a_query_closed_at_once_with_no_server_up_is_no_reply() {
    // A router without a server behind it, as while a server restarts: a plant resends.
    let server = responder().await;
    let endpoint = server.locators()[0].clone();
    let client = Link::open(short(LinkConfig::client(endpoint)))
        .await
        .unwrap();
    let key = client.keys().status("a1");
    let msg = Message::from(InputRequest {
        axis: "a1".into(),
        task: None,
    });
    match client.request(&key, &msg).await {
        Err(Error::NoReply { key: k, ended, .. }) => {
            assert_eq!(k, key);
            assert!(matches!(ended, Unanswered::Closed { .. }), "{ended:?}");
            assert!(ended.to_string().contains("closed unanswered"), "{ended}");
        }
        other => panic!("expected NoReply, got {other:?}"),
    }
    client.close().await.unwrap();
    server.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn a_queryable_that_never_answers_is_no_reply_naming_the_key() {
    let server = Link::open(short(LinkConfig::listener("tcp/127.0.0.1:0")))
        .await
        .unwrap();
    let queryable = server
        .session()
        .declare_queryable(server.keys().status("*"))
        .await
        .unwrap();
    // Hold every query unanswered, so only the timeout ends it.
    let held = tokio::spawn(async move {
        let mut held = Vec::new();
        while let Ok(query) = queryable.recv_async().await {
            held.push(query);
        }
    });
    let endpoint = server.locators()[0].clone();
    let client = Link::open(short(LinkConfig::client(endpoint.clone())))
        .await
        .unwrap();
    let key = client.keys().status("a1");
    let msg = Message::from(InputRequest {
        axis: "a1".into(),
        task: None,
    });
    match client.request(&key, &msg).await {
        Err(Error::NoReply {
            key: k,
            endpoints,
            ended,
        }) => {
            assert_eq!(k, key);
            assert_eq!(endpoints, vec![endpoint]);
            assert!(matches!(ended, Unanswered::TimedOut { .. }), "{ended:?}");
        }
        other => panic!("expected NoReply, got {other:?}"),
    }
    client.close().await.unwrap();
    server.close().await.unwrap();
    held.abort();
}

#[tokio::test(flavor = "multi_thread")]
async fn client_to_a_dead_endpoint_fails_naming_it() {
    // Bind and release a port so that nothing listens on it.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    // A refused connection is told at once, not after the connect timeout.
    let mut config = LinkConfig::client(endpoint.clone());
    config.timeout = Duration::from_secs(30);
    let started = std::time::Instant::now();
    match Link::open(config).await {
        Err(err @ Error::Open { .. }) => {
            assert!(err.to_string().contains(&endpoint), "{err}");
            assert!(err.to_string().contains("connection refused"), "{err}");
            assert!(
                started.elapsed() < Duration::from_secs(10),
                "refused only after {:?}",
                started.elapsed()
            );
        }
        Err(other) => panic!("expected Error::Open, got {other}"),
        Ok(_) => panic!("a client opened with nothing listening on {endpoint}"),
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_namespace_is_a_config_error() {
    let config = LinkConfig {
        namespace: "a/*".into(),
        ..LinkConfig::default()
    };
    assert!(matches!(Link::open(config).await, Err(Error::Config(_))));
}

#[tokio::test(flavor = "multi_thread")]
async fn a_cfg_setting_reaches_the_session() {
    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        link: ilc_link::LinkArgs,
    }
    let server = responder().await;
    let endpoint = server.locators()[0].clone();
    // The defaults point at a dead port: only the --cfg endpoint can answer.
    let cfg = format!("connect/endpoints:[\"{endpoint}\"]");
    let cli = <Cli as clap::Parser>::try_parse_from(["x", "-m", "client", "--cfg", &cfg]).unwrap();
    let config = short(cli.link.into_config(LinkConfig::client("tcp/127.0.0.1:9")));
    let client = Link::open(config).await.unwrap();
    assert_eq!(client.config().connect, [endpoint], "errors name it");
    let msg = Message::from(InputRequest {
        axis: "b".into(),
        task: None,
    });
    let reply = client.request(&client.keys().trial("b"), &msg).await;
    assert!(matches!(reply, Ok(Message::NextInput(n)) if n.iteration == 7));
}

#[tokio::test(flavor = "multi_thread")]
async fn a_token_read_that_ends_is_whole_and_any_stops_at_a_token() {
    use ilc_link::tokens;
    let server = Link::open(short(LinkConfig::listener("tcp/127.0.0.1:0")))
        .await
        .unwrap();
    let _a = server
        .session()
        .liveliness()
        .declare_token(server.keys().server_token("a"))
        .await
        .unwrap();
    let _b = server
        .session()
        .liveliness()
        .declare_token(server.keys().server_token("b"))
        .await
        .unwrap();
    let client = Link::open(short(LinkConfig::client(server.locators()[0].clone())))
        .await
        .unwrap();
    let session = client.session();
    let all = client.keys().server_tokens();

    // The tokens reach the client with its session; read until both are there.
    let mut read = tokens::read(session, &all, Duration::from_secs(2))
        .await
        .unwrap();
    for _ in 0..20 {
        if read.keys.len() == 2 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
        read = tokens::read(session, &all, Duration::from_secs(2))
            .await
            .unwrap();
    }
    read.keys.sort();
    assert_eq!(
        read,
        tokens::Tokens {
            keys: vec![
                client.keys().server_token("a"),
                client.keys().server_token("b")
            ],
            unfinished: None,
        }
    );
    assert!(tokens::any(
        session,
        &client.keys().server_token("a"),
        Duration::from_secs(2)
    )
    .await
    .unwrap());
    assert!(!tokens::any(
        session,
        &client.keys().server_token("c"),
        Duration::from_secs(1)
    )
    .await
    .unwrap());
}

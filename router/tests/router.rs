//! The real `ilc-router` binary: two client sessions that reach nobody but the router meet
//! through it, and a router told to listen nowhere says so.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use ilc_link::{Link, LinkConfig};
use ilc_proto::{InputRequest, Message};

struct Router(Child);

impl Drop for Router {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts the router on a free loopback port and returns it with the endpoint it printed.
fn start_router() -> (Router, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ilc-router"))
        .args(["--listen", "tcp/127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("ilc-router starts");
    let stdout = child.stdout.take().unwrap();
    let router = Router(child);
    let line = BufReader::new(stdout)
        .lines()
        .next()
        .expect("a line from ilc-router")
        .unwrap();
    let endpoint = line
        .strip_prefix("ilc-router listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_string();
    assert!(!endpoint.ends_with(":0"), "{endpoint}");
    (router, endpoint)
}

#[tokio::test(flavor = "multi_thread")]
async fn two_clients_meet_through_the_router() {
    let (_router, endpoint) = start_router();
    let open = || {
        let config = LinkConfig {
            timeout: Duration::from_secs(5),
            ..LinkConfig::client(endpoint.clone())
        };
        Link::open(config)
    };
    let (server, client) = (open().await.unwrap(), open().await.unwrap());
    let key = server.keys().trial("x");
    let reply = ilc_proto::encode(&Message::InputRequest(InputRequest {
        axis: "y".into(),
        task: None,
    }))
    .unwrap();
    let _queryable = server
        .session()
        .declare_queryable(&key)
        .callback(move |query| {
            use zenoh::Wait;
            query
                .reply(query.key_expr().clone(), reply.clone())
                .wait()
                .unwrap();
        })
        .await
        .unwrap();
    // The declaration reaches the router a moment after the call returns.
    let mut answer = None;
    for _ in 0..50 {
        let asked = Message::InputRequest(InputRequest {
            axis: "x".into(),
            task: None,
        });
        match client.request(&key, &asked).await {
            Ok(m) => {
                answer = Some(m);
                break;
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
    assert_eq!(
        answer,
        Some(Message::InputRequest(InputRequest {
            axis: "y".into(),
            task: None
        }))
    );
}

#[test]
fn a_router_that_listens_nowhere_is_refused() {
    let out = Command::new(env!("CARGO_BIN_EXE_ilc-router"))
        .env_remove("ILC_LISTEN")
        .env_remove("ILC_ZENOH_CONFIG")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--listen"), "{stderr}");
}

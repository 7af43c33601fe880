//! Failing fast on a refused connection.
//!
//! A Zenoh client retries its endpoints for the whole connect timeout, also when the
//! machine at the other end answers at once that nothing listens on the port. Before the
//! session opens, [`all_refused`] tries a plain TCP connection to each `tcp/` and `tls/`
//! endpoint (closing it straight away); only when every endpoint is of that kind and every
//! one is refused does the client give up at once. A timeout, a name that does not resolve or
//! any other transport leaves the decision to Zenoh.

use std::time::Duration;

/// How long one probe may take; beyond it the endpoint is not called refused.
const PROBE: Duration = Duration::from_millis(500);

/// `Some(reason)` when every endpoint refused a TCP connection.
pub(crate) async fn all_refused(endpoints: &[String]) -> Option<String> {
    if endpoints.is_empty() {
        return None;
    }
    for endpoint in endpoints {
        let address = tcp_address(endpoint)?;
        match tokio::time::timeout(PROBE, tokio::net::TcpStream::connect(address)).await {
            Ok(Err(e)) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
            _ => return None,
        }
    }
    Some(format!(
        "connection refused at {}: nothing listens there (is the server running, on that port?)",
        endpoints.join(", ")
    ))
}

/// `HOST:PORT` of a `tcp/` or `tls/` endpoint, without its `?…` or `#…` options.
fn tcp_address(endpoint: &str) -> Option<&str> {
    let rest = endpoint
        .strip_prefix("tcp/")
        .or_else(|| endpoint.strip_prefix("tls/"))?;
    let end = rest.find(['?', '#']).unwrap_or(rest.len());
    Some(&rest[..end])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_tcp_and_tls_endpoints_are_probed_without_their_options() {
        assert_eq!(tcp_address("tcp/127.0.0.1:7447"), Some("127.0.0.1:7447"));
        assert_eq!(
            tcp_address("tls/lab.example:7447#iface=eth0"),
            Some("lab.example:7447")
        );
        assert_eq!(tcp_address("tcp/[::1]:7447?prio=1"), Some("[::1]:7447"));
        assert_eq!(tcp_address("udp/127.0.0.1:7447"), None);
        assert_eq!(tcp_address("quic/127.0.0.1:7447"), None);
    }

    #[tokio::test]
    async fn a_port_nobody_listens_on_is_refused_and_a_listening_one_is_not() {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let open = format!("tcp/{}", listener.local_addr().unwrap());
        let closed = {
            let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            format!("tcp/{}", l.local_addr().unwrap())
        };
        assert!(all_refused(std::slice::from_ref(&closed)).await.is_some());
        assert!(all_refused(&[closed.clone(), open.clone()]).await.is_none());
        assert!(all_refused(&[open]).await.is_none());
        assert!(all_refused(&[closed, "udp/127.0.0.1:1".into()])
            .await
            .is_none());
        assert!(all_refused(&[]).await.is_none());
    }
}

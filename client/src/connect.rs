//! Opening the link and checking that a server is there, so that every command fails fast
//! and names the endpoint when nobody answers.

use ilc_link::{Link, LinkArgs, LinkConfig};
use ilc_proto::Message;

use crate::Error;

/// Where the client connects when no endpoint is given: a server on this machine.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// The link configuration from flags and environment over the client defaults.
pub fn config(args: LinkArgs) -> LinkConfig {
    args.into_config(LinkConfig::client(DEFAULT_ENDPOINT))
}

/// Opens the session; in client mode this fails within the timeout if no endpoint answers.
pub async fn open(config: LinkConfig) -> Result<Link, Error> {
    Ok(Link::open(config).await?)
}

/// The endpoints a failure message should name.
pub fn endpoints(link: &Link) -> Vec<String> {
    let config = link.config();
    if config.connect.is_empty() {
        config.listen.clone()
    } else {
        config.connect.clone()
    }
}

/// Fails with [`Error::NoServer`] unless some server's liveliness token is visible.
pub async fn require_server(link: &Link) -> Result<(), Error> {
    if visible(link, &link.keys().server_tokens()).await? {
        return Ok(());
    }
    Err(Error::NoServer {
        namespace: link.keys().namespace().to_string(),
        endpoints: endpoints(link),
    })
}

/// Fails with [`Error::NoSuchServer`] unless the server named `name` is visible.
pub async fn require_named_server(link: &Link, name: &str) -> Result<(), Error> {
    if visible(link, &link.keys().server_token(name)).await? {
        return Ok(());
    }
    Err(Error::NoSuchServer {
        name: name.to_string(),
        namespace: link.keys().namespace().to_string(),
        endpoints: endpoints(link),
    })
}

/// Whether a liveliness token matching `key` is visible.
async fn visible(link: &Link, key: &str) -> Result<bool, Error> {
    Ok(ilc_link::tokens::any(link.session(), key, link.config().timeout).await?)
}

/// One request whose reply must be `T` (an `ErrorReply` is already [`ilc_link::Error::Refused`]).
pub async fn request<T>(link: &Link, key: &str, msg: Message) -> Result<T, Error>
where
    T: TryFrom<Message, Error = ilc_proto::ProtoError>,
{
    let reply = link.request(key, &msg).await?;
    let got = reply.name();
    T::try_from(reply).map_err(|_| Error::Unexpected {
        expected: std::any::type_name::<T>()
            .rsplit("::")
            .next()
            .unwrap_or("reply"),
        got,
    })
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;

    /// A port nobody listens on: bound, read back, released.
    fn dead_endpoint() -> String {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        format!("tcp/127.0.0.1:{port}")
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn a_dead_endpoint_fails_to_open_naming_the_endpoint() {
        let endpoint = dead_endpoint();
        let config = LinkConfig {
            timeout: Duration::from_millis(300),
            ..LinkConfig::client(endpoint.clone())
        };
        let err = match open(config).await {
            Ok(_) => panic!("opened a session to a dead endpoint"),
            Err(e) => e.to_string(),
        };
        assert!(err.contains(&endpoint), "{err}");
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn a_peer_with_no_server_around_is_told_so() {
        let endpoint = dead_endpoint();
        let config = LinkConfig {
            timeout: Duration::from_millis(300),
            connect: vec![endpoint.clone()],
            ..LinkConfig::default()
        };
        let link = open(config).await.unwrap();
        let err = require_server(&link).await.unwrap_err();
        assert!(matches!(err, Error::NoServer { .. }), "{err}");
        assert!(err.to_string().contains(&endpoint), "{err}");
    }
}

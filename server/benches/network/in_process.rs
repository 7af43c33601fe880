//! An `ilc-server` in this process, its state on the scratch disk, and a plant's link to it.

use std::path::Path;
use std::time::Duration;

use ilc_link::{Link, LinkConfig};
use ilc_server::{Durability, ServerConfig};

use crate::trial::axis_config;

/// Axes `ax0`, `ax1`, … of `n` samples, listening on a free loopback port.
pub fn server_config(
    scratch: &Path,
    durability: Durability,
    axes: usize,
    n: usize,
) -> anyhow::Result<(ServerConfig, tempfile::TempDir)> {
    let dir = tempfile::tempdir_in(scratch)?;
    let mut config = ServerConfig::embedded_default();
    config.link = LinkConfig::listener("tcp/127.0.0.1:0");
    config.state_dir = dir.path().to_path_buf();
    config.durability = durability;
    config.axes = (0..axes)
        .map(|i| axis_config(format!("ax{i}"), n))
        .collect();
    Ok((config, dir))
}

/// A plant's link, with a timeout long enough for a loaded machine.
pub async fn client_of(locator: &str) -> anyhow::Result<Link> {
    let mut config = LinkConfig::client(locator);
    config.timeout = Duration::from_secs(60);
    Ok(Link::open(config).await?)
}

//! Where a recording goes: a file, a running viewer, a spawned one.

use std::net::ToSocketAddrs;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};

/// Where the recording goes.
#[derive(Debug, Clone)]
pub enum Target {
    /// An .rrd file.
    File(PathBuf),
    /// A running viewer (or gRPC server) at this URL, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
    /// A `rerun` viewer started from PATH.
    Spawn,
}

/// Rerun's default gRPC address (what `rerun` listens on).
pub const DEFAULT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

impl Target {
    pub(super) fn describe(&self) -> String {
        match self {
            Target::File(p) => p.display().to_string(),
            Target::Connect(url) => format!("the rerun viewer at {url}"),
            Target::Spawn => "the spawned rerun viewer".into(),
        }
    }
}

/// The `host:port` of a `rerun+http://host:port/proxy` URL.
pub(super) fn address_of(url: &str) -> Result<String> {
    let rest = url
        .strip_prefix("rerun+http://")
        .or_else(|| url.strip_prefix("rerun+https://"))
        .or_else(|| url.strip_prefix("rerun://"));
    match rest
        .and_then(|r| r.split('/').next())
        .filter(|a| !a.is_empty())
    {
        Some(a) => Ok(a.to_owned()),
        None => bail!("--connect: expected a rerun gRPC URL like {DEFAULT_URL}, found `{url}`"),
    }
}

/// Fails, naming the URL, unless something accepts a TCP connection at its address within 2 s.
pub(super) fn check_listening(url: &str) -> Result<()> {
    let address = address_of(url)?;
    let addrs: Vec<_> = address
        .to_socket_addrs()
        .with_context(|| format!("--connect {url}: cannot resolve {address}"))?
        .collect();
    for a in &addrs {
        if std::net::TcpStream::connect_timeout(a, Duration::from_secs(2)).is_ok() {
            return Ok(());
        }
    }
    bail!(
        "--connect {url}: no rerun viewer is listening at {address} (start one with `rerun`, or use --spawn)"
    )
}

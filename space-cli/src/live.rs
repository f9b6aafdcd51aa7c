//! `space eval --live`: the rollouts streamed to a Foxglove app while they
//! run, through the Foxglove SDK's WebSocket server (Foxglove's WebSocket
//! protocol; in the app: Open connection → Foxglove WebSocket →
//! `ws://HOST:PORT`, then a 3D panel with fixed frame `base`).
//!
//! The messages are the ones `--record` writes to a file (one
//! [`Streamer`] for both). The evaluation waits until a client subscribes
//! to one of the topics, so the first rollout is not missed, then runs its
//! rollouts one after another, paced so that simulated time passes at
//! `--live-speed` × the wall clock (the log times are the wall clock at
//! speed 1). Nothing is kept for a client that connects later: record the
//! rollouts as well (`--record N`) to watch them again. After the last
//! rollout the server stays up for up to [`LINGER`] while a client is
//! connected, so that the messages queued for it go out.

use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context as _, Result};
use foxglove::{Context, WebSocketServerHandle};
use space_sim::tasks::rollout::{RolloutOutcome, SceneFrame, SceneTrace};
use space_sim::tasks::Layout;

use crate::engine::EvalWatcher;
use crate::foxglove::Streamer;

/// The address `--live` serves on when none is given.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// How long the server keeps a connected client after the last message, so
/// that the messages still queued for it are sent.
pub const LINGER: Duration = Duration::from_secs(3);

/// A live view: the WebSocket server and the streamer feeding it.
pub struct Live {
    _ctx: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    streamer: Streamer,
    speed: f64,
    origin_ns: u64,
    wall_origin: Instant,
}

/// Split `HOST:PORT` (port 0: any free port).
fn host_port(addr: &str) -> Result<(String, u16)> {
    let (host, port) = addr
        .rsplit_once(':')
        .with_context(|| format!("--live {addr}: give HOST:PORT, e.g. {DEFAULT_ADDR}"))?;
    let port = port
        .parse()
        .with_context(|| format!("--live {addr}: the port must be a number from 0 to 65535"))?;
    Ok((host.trim_matches(['[', ']']).to_string(), port))
}

impl Live {
    /// Serve on `addr` (`HOST:PORT`), print the address to connect to, and
    /// wait until a client subscribes to a topic. `speed`: simulated
    /// seconds per wall-clock second (> 0).
    pub fn start(addr: &str, speed: f64) -> Result<Self> {
        if !(speed.is_finite() && speed > 0.0) {
            anyhow::bail!("--live-speed {speed}: give a positive number (1: real time)");
        }
        let (host, port) = host_port(addr)?;
        let ctx = Context::new();
        let now_ns = unix_now_ns();
        let streamer = Streamer::new(&ctx, now_ns);
        let server = ctx
            .websocket_server()
            .name("space eval")
            .bind(host.clone(), port)
            .start_blocking()
            .with_context(|| format!("cannot serve the live view on {addr}"))?;
        let shown = if host.contains(':') {
            format!("[{host}]")
        } else {
            host
        };
        eprintln!(
            "live view on ws://{shown}:{}: in Foxglove, Open connection → Foxglove WebSocket \
             → this address, then a 3D panel (fixed frame `base`); waiting for it to subscribe",
            server.port()
        );
        while !streamer.watched() {
            std::thread::sleep(Duration::from_millis(20));
        }
        // the 3D panel subscribes to its topics one after another
        std::thread::sleep(Duration::from_millis(300));
        let origin_ns = unix_now_ns();
        let mut streamer = streamer;
        streamer.set_origin(origin_ns);
        Ok(Self {
            _ctx: ctx,
            server: Some(server),
            streamer,
            speed,
            origin_ns,
            wall_origin: Instant::now(),
        })
    }

    /// Sleep until the wall clock reaches log time `ns` at the set speed.
    fn pace(&self, ns: u64) {
        let sim = Duration::from_nanos(ns.saturating_sub(self.origin_ns));
        let due = self.wall_origin + sim.div_f64(self.speed);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }

    /// Stop the server once the last messages have gone out.
    ///
    /// Stopping drops whatever is still queued for a client, and nothing
    /// in the protocol acknowledges data, so the server lingers until every
    /// client has disconnected or [`LINGER`] has passed: without it the
    /// last rollout's end note, queued a moment before, was lost in 1 of 6
    /// test runs on a loaded machine.
    pub fn finish(mut self) {
        if let Some(server) = self.server.take() {
            let since = Instant::now();
            while server.client_count() > 0 && since.elapsed() < LINGER {
                std::thread::sleep(Duration::from_millis(20));
            }
            server.stop().wait_blocking();
        }
    }
}

impl EvalWatcher for Live {
    fn begin(&mut self, index: usize, layout: &Layout) {
        self.streamer.begin(index, layout.eval_index, layout.seed);
        self.pace(self.streamer.start_ns());
    }

    fn frame(&mut self, trace: &SceneTrace, frame: &SceneFrame) {
        let ns = self.streamer.frame(trace, frame);
        self.pace(ns);
    }

    fn end(&mut self, outcome: &RolloutOutcome) {
        self.streamer.end(outcome);
    }
}

fn unix_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_address_is_host_and_port() {
        assert_eq!(
            host_port("127.0.0.1:8765").unwrap(),
            ("127.0.0.1".into(), 8765)
        );
        assert_eq!(host_port("[::1]:0").unwrap(), ("::1".into(), 0));
        let e = format!("{:#}", host_port("localhost").unwrap_err());
        assert!(e.contains("HOST:PORT"), "{e}");
        assert!(host_port("localhost:http").is_err());
        assert!(Live::start(DEFAULT_ADDR, 0.0).is_err());
    }
}

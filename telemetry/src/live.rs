//! The Foxglove live view: the SDK's WebSocket server on a tokio runtime of one worker thread
//! of its own. Logging to it never waits: the SDK queues each client's messages in a bounded
//! queue and drops what a slow client cannot take.

use crate::mcap_log::SchemaDef;
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use std::net::SocketAddr;
use std::sync::Arc;

/// Default address of the live view.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Why the live view did not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// Not `host:port`.
    #[error("--live {addr}: not an address (expected IP:PORT, e.g. {DEFAULT_ADDR})")]
    Address {
        /// What was given.
        addr: String,
    },
    /// The address cannot be bound.
    #[error("--live {addr}: cannot listen there: {reason}")]
    Bind {
        /// The address.
        addr: String,
        /// Why.
        reason: String,
    },
}

/// Where a person's inputs from the app go (`[operator] kind = "live"`): called on the live
/// view's thread, must not block.
pub type InputSink = Arc<dyn Fn(common::hand::HandInput) + Send + Sync>;

/// What the live view did with what clients published.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InputCounts {
    /// Messages taken as inputs.
    pub accepted: u64,
    /// Refused, by reason (`topic`, `json`, `value`).
    pub refused: std::collections::BTreeMap<String, u64>,
}

/// Takes what clients publish (the client-publish capability).
struct Inputs {
    sink: InputSink,
    counts: Arc<std::sync::Mutex<InputCounts>>,
}

impl foxglove::websocket::ServerListener for Inputs {
    fn on_message_data(
        &self,
        _client: foxglove::websocket::Client,
        channel: &foxglove::websocket::ClientChannel,
        payload: &[u8],
    ) {
        let parsed = crate::operator::parse(&channel.topic, payload);
        if let Ok(mut c) = self.counts.lock() {
            match parsed {
                Ok(_) => c.accepted += 1,
                Err(why) => *c.refused.entry(why.to_string()).or_default() += 1,
            }
        }
        if let Ok(input) = parsed {
            (self.sink)(input);
        }
    }
}

/// A running live view.
pub struct Live {
    /// What clients published, if they may (see [`Live::start_with_inputs`]).
    pub inputs: Option<Arc<std::sync::Mutex<InputCounts>>>,
    context: Arc<Context>,
    server: Option<foxglove::WebSocketServerHandle>,
    runtime: Option<tokio::runtime::Runtime>,
    addr: SocketAddr,
}

fn parse(addr: &str) -> Result<SocketAddr, LiveError> {
    addr.parse().map_err(|_| LiveError::Address {
        addr: addr.to_string(),
    })
}

/// Refuse an address that is not `IP:PORT` or cannot be listened on now (for a program that
/// hands the address to another one, before anything starts).
pub fn check_addr(addr: &str) -> Result<(), LiveError> {
    std::net::TcpListener::bind(parse(addr)?).map_err(|e| LiveError::Bind {
        addr: addr.to_string(),
        reason: e.to_string(),
    })?;
    Ok(())
}

impl Live {
    /// Serve on `addr` (`IP:PORT`; port 0: any free one).
    pub fn start(addr: &str) -> Result<Live, LiveError> {
        Live::start_with_inputs(addr, None)
    }

    /// [`Live::start`], and with `inputs` let clients publish a person's inputs on
    /// [`crate::operator::TOPICS`] (JSON), each parsed at the edge and handed to `inputs`.
    pub fn start_with_inputs(addr: &str, inputs: Option<InputSink>) -> Result<Live, LiveError> {
        let parsed = parse(addr)?;
        let bind = |reason: String| LiveError::Bind {
            addr: addr.to_string(),
            reason,
        };
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("live-view")
            .enable_all()
            .build()
            .map_err(|e| bind(e.to_string()))?;
        let context = Context::new();
        let counts = inputs
            .as_ref()
            .map(|_| Arc::new(std::sync::Mutex::new(InputCounts::default())));
        let mut server = WebSocketServer::new();
        if let (Some(sink), Some(counts)) = (inputs, &counts) {
            server = server
                .capabilities([foxglove::websocket::Capability::ClientPublish])
                .supported_encodings(["json"])
                .listener(Arc::new(Inputs {
                    sink,
                    counts: counts.clone(),
                }));
        }
        let server = server
            .name(format!("teleop {}", env!("CARGO_PKG_VERSION")))
            .bind(parsed.ip().to_string(), parsed.port())
            .context(&context)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|e| bind(e.to_string()))?;
        let addr = SocketAddr::new(parsed.ip(), server.port());
        Ok(Live {
            inputs: counts,
            context,
            server: Some(server),
            runtime: Some(runtime),
            addr,
        })
    }

    /// Where it listens (with the port actually bound).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// A channel on `topic`.
    pub fn channel(
        &self,
        topic: &str,
        schema: &SchemaDef,
        message_encoding: &str,
    ) -> Option<Arc<RawChannel>> {
        ChannelBuilder::new(topic)
            .context(&self.context)
            .message_encoding(message_encoding)
            .schema(Schema::new(
                schema.name.clone(),
                schema.encoding.clone(),
                schema.data.clone(),
            ))
            .build_raw()
            .map_err(|e| tracing::warn!("live view: channel {topic}: {e}"))
            .ok()
    }

    /// Send one message to whoever is subscribed (never waits).
    pub fn log(channel: &RawChannel, log_ns: u64, data: &[u8]) {
        channel.log_with_meta(data, PartialMetadata::with_log_time(log_ns));
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        // Stop without waiting for the clients: one that stopped reading would hold its task
        // (and us) forever. The runtime then gives what is left a moment and drops it.
        if let Some(server) = self.server.take() {
            server.stop().detach_all();
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(std::time::Duration::from_millis(500));
        }
    }
}

//! The optional Foxglove-compatible endpoint (`--foxglove ADDR`) for supervisors: the `foxglove`
//! crate's WebSocket server (`foxglove.sdk.v1`) carrying the same protobuf bytes zenoh carries —
//! no transcoding — under topics `/spirit/<robot>/<suffix>`, plus `/spirit/<robot>/scene` as
//! `foxglove.SceneUpdate` with the covariance glyphs as spheres (orientation = eigenvectors,
//! size = 2kσ per axis, i.e. twice the radii).
//!
//! The endpoint has no token and no TLS (the Foxglove app connects to `ws://`), so it binds to
//! loopback by default; a supervisor on another site reaches it through an SSH tunnel or a
//! reverse proxy that authenticates. Binding elsewhere is an explicit choice and is logged.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;

use foxglove::messages::{
    Color, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3,
};
use foxglove::{
    ChannelBuilder, Context, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};
use prost::Message;
use spirit_core::msg::schema::{WireMessage, descriptor_for};

use crate::protocol::{EllipsoidId, ServerMessage};

/// The running endpoint and its channels (created on first use per topic).
pub struct FoxgloveEndpoint {
    context: Arc<Context>,
    robot: String,
    channels: HashMap<String, Arc<RawChannel>>,
    server: Option<WebSocketServerHandle>,
    port: u16,
}

impl FoxgloveEndpoint {
    /// Serves on `addr` (port 0: any free one) from the current tokio runtime.
    pub async fn start(addr: SocketAddr, robot: &str) -> Result<Self, String> {
        if !addr.ip().is_loopback() {
            tracing::warn!(
                %addr,
                "the Foxglove endpoint has no token and no TLS and is bound beyond loopback"
            );
        }
        let context = Context::new();
        let server = WebSocketServer::new()
            .name("spirit-xr-bridge")
            .bind(addr.ip().to_string(), addr.port())
            .context(&context)
            .tokio_runtime(&tokio::runtime::Handle::current())
            .start()
            .await
            .map_err(|e| format!("Foxglove endpoint on {addr}: {e}"))?;
        let port = server.port();
        Ok(Self {
            context,
            robot: robot.to_string(),
            channels: HashMap::new(),
            server: Some(server),
            port,
        })
    }

    /// The port it serves on.
    pub fn port(&self) -> u16 {
        self.port
    }

    fn channel(&mut self, suffix: &str, schema: &str) -> Option<Arc<RawChannel>> {
        let topic = format!("/spirit/{}/{suffix}", self.robot);
        if let Some(c) = self.channels.get(&topic) {
            return Some(Arc::clone(c));
        }
        let descriptor = descriptor_for(schema)?;
        let channel = ChannelBuilder::new(&topic)
            .message_encoding("protobuf")
            .schema(Schema::new(schema, "protobuf", descriptor))
            .context(&self.context)
            .build_raw()
            .map_err(|e| tracing::warn!(%topic, error = %e, "cannot advertise on Foxglove"))
            .ok()?;
        self.channels.insert(topic, Arc::clone(&channel));
        Some(channel)
    }

    /// Forwards one zenoh sample's bytes unchanged (schemas the bridge does not know are not
    /// advertised).
    pub fn forward(&mut self, suffix: &str, schema: Option<&str>, payload: &[u8]) {
        if let Some(schema) = schema
            && let Some(channel) = self.channel(suffix, schema)
        {
            channel.log(payload);
        }
    }

    /// Publishes the glyphs of an `Ellipsoids` message as a `foxglove.SceneUpdate` on `scene`.
    pub fn scene(&mut self, stamp_ns: i64, message: &ServerMessage) {
        let ServerMessage::Ellipsoids { items, .. } = message else {
            return;
        };
        let update = scene_update(stamp_ns, items);
        if let Some(channel) = self.channel("scene", SceneUpdate::SCHEMA_NAME) {
            channel.log(&update.encode_to_vec());
        }
    }
}

impl Drop for FoxgloveEndpoint {
    fn drop(&mut self) {
        if let Some(s) = self.server.take() {
            // Stopping waits on the runtime; let it finish in the background.
            drop(s.stop());
        }
    }
}

/// One entity, `covariance`, holding a sphere per glyph (world frame).
pub fn scene_update(stamp_ns: i64, items: &[crate::protocol::EllipsoidMessage]) -> SceneUpdate {
    let stamp = Timestamp::new(
        u32::try_from(stamp_ns.max(0) / 1_000_000_000).unwrap_or(u32::MAX),
        (stamp_ns.max(0) % 1_000_000_000) as u32,
    );
    let spheres = items
        .iter()
        .map(|e| {
            let q = e.rotation.quaternion();
            let alpha = if e.id == EllipsoidId::Translation {
                0.35
            } else {
                0.6
            };
            SpherePrimitive {
                pose: Some(Pose {
                    position: Some(Vector3 {
                        x: e.center_in_world.x,
                        y: e.center_in_world.y,
                        z: e.center_in_world.z,
                    }),
                    orientation: Some(Quaternion {
                        x: q.i,
                        y: q.j,
                        z: q.k,
                        w: q.w,
                    }),
                }),
                size: Some(Vector3 {
                    x: 2.0 * e.radii_m.x,
                    y: 2.0 * e.radii_m.y,
                    z: 2.0 * e.radii_m.z,
                }),
                color: Some(Color {
                    r: 0.2,
                    g: 0.75,
                    b: 0.45,
                    a: alpha,
                }),
            }
        })
        .collect();
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(stamp),
            frame_id: "world".into(),
            id: "covariance".into(),
            spheres,
            ..SceneEntity::default()
        }],
    }
}

//! [`BridgeScene`]: what the bridge knows of the robot, fed by the raw zenoh samples it receives,
//! and the protocol messages each sample turns into. Pure: no I/O, no clock, no async.
//!
//! Frames (DESIGN §2): the cloud arrives in the sensor frame and is placed with the
//! `world_from_sensor` of the robot state nearest its stamp; the fixture target and the glyphs
//! are built by the same core functions the authority node and the console use
//! (`viewer::Perceived`, `lie::covariance_glyph::estimate_glyphs`).

use foxglove::messages::{CompressedImage, PointCloud as FoxgloveCloud};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use spirit_core::lie::covariance_glyph::{Ellipsoid, estimate_glyphs};
use spirit_core::msg::Topic;
use spirit_core::msg::convert::{ReceivedEstimate, task_mode_to_wire};
use spirit_core::sim::{HapticSnapshot, RobotSnapshot, TaskTolerances};
use spirit_core::task_mode::TaskMode;
use spirit_core::twin::DigitalTwin;
use spirit_core::viewer::{
    AuthorityView, DecodeError, Decoded, Perceived, SceneContent, SensorPoseHistory, SourceView,
    decode,
};

use crate::protocol::{
    CameraFrame, CloudMessage, EllipsoidId, EllipsoidMessage, EventMessage, Mesh, PoseId,
    QuantisedCloud, ServerMessage, Telemetry,
};

/// Robot states kept to place clouds and estimates by their stamp (at 1 kHz: 2 s).
const SENSOR_HISTORY: usize = 2048;

/// A `scene` message is used while it draws an estimate no more than this older than the
/// newest estimate (ns); beyond, the authority side has stopped publishing it and the bridge
/// derives the scene itself again.
const SCENE_CURRENT_NS: i64 = 1_000_000_000;

/// Length of the target's axes at whose tips the rotation ellipses sit (m): core's, the
/// console's and the `scene` topic's.
pub use spirit_core::viewer::GLYPH_AXIS_M;

/// Why a sample was not turned into messages.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IngestError {
    /// Another schema than the topic carries, bytes that do not decode, or invalid values
    /// (core's `viewer::decode`, as the console refuses them).
    #[error(transparent)]
    Decode(#[from] DecodeError),
    /// Valid, but not usable yet or not representable (explained).
    #[error("{topic}: {why}")]
    Unusable {
        /// Topic suffix.
        topic: String,
        /// Why.
        why: String,
    },
}

/// The scene the bridge serves.
#[derive(Debug)]
pub struct BridgeScene {
    world_from_partition: [Isometry3<f64>; 4],
    tolerances: TaskTolerances,
    k_sigma: f64,
    twin_mesh: Mesh,
    robot: Option<RobotSnapshot>,
    sensor_history: SensorPoseHistory,
    hand: Option<HapticSnapshot>,
    estimate: Option<ReceivedEstimate>,
    authority: Option<AuthorityView>,
    /// The newest `scene` from the authority side (absent from recordings made before it).
    scene: Option<SceneContent>,
}

impl BridgeScene {
    /// A scene on `twin`, drawing covariance glyphs at `k_sigma` σ.
    pub fn new(twin: &DigitalTwin, k_sigma: f64) -> Result<Self, String> {
        let merged = twin.merged_mesh().map_err(|e| format!("twin mesh: {e}"))?;
        let twin_mesh = Mesh {
            id: 0,
            name: "twin".into(),
            vertices: merged
                .vertices()
                .iter()
                .map(|p| [p.x as f32, p.y as f32, p.z as f32])
                .collect(),
            triangles: merged.triangles().to_vec(),
        };
        Ok(Self {
            world_from_partition: TaskMode::ALL.map(|m| twin.partition(m).world_from_partition),
            tolerances: TaskTolerances::default(),
            k_sigma,
            twin_mesh,
            robot: None,
            sensor_history: SensorPoseHistory::new(SENSOR_HISTORY),
            hand: None,
            estimate: None,
            authority: None,
            scene: None,
        })
    }

    /// The twin's mesh (sent once per connection).
    pub fn twin_mesh(&self) -> &Mesh {
        &self.twin_mesh
    }

    /// Turns one sample on `spirit/<robot>/<suffix>` into the messages it changes, each with the
    /// stamp of the sample it came from. Topics viewers do not need (commands, feedback) give
    /// none.
    pub fn ingest(
        &mut self,
        suffix: &str,
        schema: Option<&str>,
        payload: &[u8],
    ) -> Result<Vec<(i64, ServerMessage)>, IngestError> {
        // Another camera a deployment adds under `camera/` is decoded as the depth camera is.
        let topic = match Topic::from_suffix(suffix) {
            Some(topic) => topic,
            None if suffix.starts_with("camera/") => Topic::CameraDepth,
            None => return Ok(Vec::new()),
        };
        match decode(topic, schema, payload)? {
            Decoded::Cloud(m) => self.cloud(suffix, &m).map(|c| vec![c]),
            Decoded::Robot(r) => {
                self.sensor_history.insert(r.stamp_ns, r.world_from_sensor);
                let stamp = r.stamp_ns;
                self.robot = Some(r);
                Ok(vec![(stamp, self.poses())])
            }
            Decoded::Haptic(h) => {
                let stamp = h.stamp_ns;
                self.hand = Some(h);
                Ok(vec![(stamp, self.poses())])
            }
            Decoded::Estimate(received) => {
                let stamp = received.input.stamp_ns;
                self.estimate = Some(received);
                let mut out = vec![(stamp, self.poses()), (stamp, self.ellipsoids())];
                out.extend(self.telemetry());
                Ok(out)
            }
            Decoded::Scene(content) => {
                let stamp = content.stamp_ns;
                self.scene = Some(*content);
                Ok(vec![(stamp, self.poses()), (stamp, self.ellipsoids())])
            }
            Decoded::Authority(a) => {
                self.authority = Some(a);
                Ok(self.telemetry().into_iter().collect())
            }
            Decoded::AuthorityEvent { stamp_ns, event: m } => Ok(vec![(
                stamp_ns,
                ServerMessage::Event(EventMessage {
                    old_alpha: finite_or(m.old_alpha, 1.0),
                    new_alpha: finite_or(m.new_alpha, 1.0),
                    source: source_byte(m.source),
                    refusal: m.refusal,
                    reason: m.reason,
                    reason_detail: m.reason_detail,
                }),
            )]),
            Decoded::Image(m) => Self::camera(suffix, &m).map(|c| vec![c]),
            // Commands and feedback are not drawn in XR.
            Decoded::HapticFeedback { .. }
            | Decoded::Wrench { .. }
            | Decoded::Pedal { .. }
            | Decoded::NoMessage => Ok(Vec::new()),
        }
    }

    /// The authority side's `scene`, while it draws the newest estimate (within
    /// [`SCENE_CURRENT_NS`]); `None`: derive the scene here (a recording from before the topic,
    /// or an authority node that stopped publishing it).
    pub fn current_scene(&self) -> Option<&SceneContent> {
        let scene = self.scene.as_ref()?;
        let newest = self
            .estimate
            .as_ref()
            .map_or(i64::MIN, |e| e.input.stamp_ns);
        (scene.estimate_stamp_ns >= newest.saturating_sub(SCENE_CURRENT_NS)).then_some(scene)
    }

    /// `(world_from_partition, s_a)`: the `scene` topic's while it is current, else those of
    /// the latest estimate, if it and a robot state exist (core's [`Perceived`], the console's
    /// too).
    fn perceived(&self) -> Option<(Isometry3<f64>, Isometry3<f64>)> {
        if let Some(s) = self.current_scene() {
            return Some((s.world_from_partition, s.fixture_target));
        }
        let e = self.estimate.as_ref()?;
        let p = Perceived::of(
            &self.world_from_partition,
            &self.tolerances,
            &e.partition_from_sensor,
            e.input.mode,
            e.input.stamp_ns,
            &self.sensor_history,
            self.robot.as_ref()?,
        )?;
        Some((p.world_from_partition, p.fixture_target))
    }

    fn poses(&self) -> ServerMessage {
        let mut poses = Vec::new();
        if let Some(r) = &self.robot {
            poses.push((PoseId::Tool, r.world_from_tool));
            poses.push((PoseId::Sensor, r.world_from_sensor));
            poses.push((
                PoseId::Base,
                Isometry3::from_parts(
                    Translation3::from(r.base_in_world().coords),
                    UnitQuaternion::identity(),
                ),
            ));
        }
        if let Some(h) = &self.hand {
            poses.push((PoseId::Hand, h.world_from_hand));
        }
        if let Some((partition, target)) = self.perceived() {
            poses.push((PoseId::PerceivedPartition, partition));
            poses.push((PoseId::FixtureTarget, target));
        }
        ServerMessage::Poses(poses)
    }

    fn ellipsoids(&self) -> ServerMessage {
        let k_sigma = self.k_sigma as f32;
        if let Some(s) = self.current_scene() {
            let items = s.glyphs.as_ref().map_or_else(Vec::new, |g| {
                let g = g.at_k(s.k_sigma, self.k_sigma);
                let [rx, ry, rz] = &g.rotation;
                vec![
                    glyph(EllipsoidId::Translation, &g.translation),
                    glyph(EllipsoidId::RotationX, rx),
                    glyph(EllipsoidId::RotationY, ry),
                    glyph(EllipsoidId::RotationZ, rz),
                ]
            });
            return ServerMessage::Ellipsoids { k_sigma, items };
        }
        let (Some(e), Some((partition, target))) = (self.estimate.as_ref(), self.perceived())
        else {
            return ServerMessage::Ellipsoids {
                k_sigma,
                items: Vec::new(),
            };
        };
        if e.input.perception_error.is_some() {
            return ServerMessage::Ellipsoids {
                k_sigma,
                items: Vec::new(),
            };
        }
        let items = match estimate_glyphs(
            &e.input.covariance,
            &partition,
            &target,
            GLYPH_AXIS_M,
            self.k_sigma,
        ) {
            Ok((translation, [rx, ry, rz])) => vec![
                glyph(EllipsoidId::Translation, &translation),
                glyph(EllipsoidId::RotationX, &rx),
                glyph(EllipsoidId::RotationY, &ry),
                glyph(EllipsoidId::RotationZ, &rz),
            ],
            Err(_) => Vec::new(),
        };
        ServerMessage::Ellipsoids { k_sigma, items }
    }

    /// The telemetry message, stamped with its authority state's stamp (so a viewer can match
    /// it to the published state), once an authority state arrived.
    fn telemetry(&self) -> Option<(i64, ServerMessage)> {
        let a = self.authority.clone()?;
        let stamp = a.stamp_ns;
        let e = self.estimate.as_ref();
        let t = ServerMessage::Telemetry(Telemetry {
            alpha: a.alpha as f32,
            metric: a.metric as f32,
            beta: a.beta as f32,
            estimate_trace: e.map_or(-1.0, |e| e.input.covariance.trace() as f32),
            estimate_latency_ms: e.map_or(-1.0, |e| e.latency_ms() as f32),
            source: source_view_byte(a.source),
            mode: a.mode.map_or(0, |m| task_mode_to_wire(m) as u8),
            estimate_valid: e.is_some_and(|e| {
                e.input.perception_error.is_none()
                    && e.input.covariance.iter().all(|v| v.is_finite())
            }),
            reason: a.reason,
            reason_detail: a.reason_detail,
            refused: a.refused,
            method: e.map(|e| e.method.clone()).unwrap_or_default(),
        });
        Some((stamp, t))
    }

    fn cloud(&self, topic: &str, m: &FoxgloveCloud) -> Result<(i64, ServerMessage), IngestError> {
        let unusable = |why: String| IngestError::Unusable {
            topic: topic.to_string(),
            why,
        };
        let (points, rgb) = cloud_points(m).map_err(unusable)?;
        let stamp = foxglove_stamp_ns(m.timestamp.as_ref());
        let world_from_cloud = self
            .sensor_history
            .world_from_cloud(&m.frame_id, stamp)
            .ok_or_else(|| {
                unusable("no robot state yet to place the sensor cloud in the world".into())
            })?;
        let cloud = QuantisedCloud::quantise(&points, rgb.as_deref());
        Ok((
            stamp,
            ServerMessage::Cloud(CloudMessage {
                id: 0,
                world_from_cloud,
                total_points: cloud.len() as u32,
                cloud,
            }),
        ))
    }

    fn camera(topic: &str, m: &CompressedImage) -> Result<(i64, ServerMessage), IngestError> {
        let unusable = |why: String| IngestError::Unusable {
            topic: topic.to_string(),
            why,
        };
        let format = m.format.to_ascii_lowercase();
        if format != "jpeg" && format != "jpg" {
            return Err(unusable(format!(
                "format {:?}: the XR protocol carries JPEG frames",
                m.format
            )));
        }
        let size = image::ImageReader::with_format(
            std::io::Cursor::new(&m.data[..]),
            image::ImageFormat::Jpeg,
        )
        .into_dimensions()
        .map_err(|e| unusable(format!("not a JPEG image: {e}")))?;
        let stamp = foxglove_stamp_ns(m.timestamp.as_ref());
        Ok((
            stamp,
            ServerMessage::Camera(CameraFrame {
                name: topic.trim_start_matches("camera/").to_string(),
                width: u16::try_from(size.0).unwrap_or(u16::MAX),
                height: u16::try_from(size.1).unwrap_or(u16::MAX),
                jpeg: m.data.to_vec(),
            }),
        ))
    }
}

/// A Foxglove timestamp in ns (0 when absent: such a sample is placed with the newest pose).
fn foxglove_stamp_ns(t: Option<&foxglove::messages::Timestamp>) -> i64 {
    t.map_or(0, |t| {
        i64::from(t.sec()) * 1_000_000_000 + i64::from(t.nsec())
    })
}

fn finite_or(v: f64, fallback: f32) -> f32 {
    if v.is_finite() { v as f32 } else { fallback }
}

/// PROTOCOL.md's source byte: 0 unspecified, 1 uncertainty, 2 pedal, 3 fail-safe.
fn source_view_byte(source: SourceView) -> u8 {
    match source {
        SourceView::Unknown => 0,
        SourceView::Uncertainty => 1,
        SourceView::Pedal => 2,
        SourceView::Failsafe => 3,
    }
}

fn source_byte(source: i32) -> u8 {
    u8::try_from(source).ok().filter(|s| *s <= 3).unwrap_or(0)
}

fn glyph(id: EllipsoidId, e: &Ellipsoid) -> EllipsoidMessage {
    EllipsoidMessage {
        id,
        center_in_world: e.center_in_world,
        rotation: e.rotation(),
        radii_m: e.radii_m,
    }
}

/// Points of a cloud and, if it has them, their 8-bit colours.
pub type PointsAndColours = (Vec<Point3<f32>>, Option<Vec<[u8; 3]>>);

/// Reads one coordinate of a point from its bytes.
type CoordReader = Box<dyn Fn(&[u8]) -> f32>;

/// Points and optional 8-bit colour of a `foxglove.PointCloud`: x, y, z as float32 or float64,
/// colour from uint8 `red`, `green`, `blue` fields when all three exist.
pub fn cloud_points(m: &FoxgloveCloud) -> Result<PointsAndColours, String> {
    use foxglove::messages::packed_element_field::NumericType;
    let stride = m.point_stride as usize;
    if stride == 0 || !m.data.len().is_multiple_of(stride) {
        return Err(format!(
            "{} bytes of data with stride {stride}: not a whole number of points",
            m.data.len()
        ));
    }
    let field = |name: &str| m.fields.iter().find(|f| f.name == name);
    let n = m.data.len() / stride;
    let coord = |name: &'static str| -> Result<CoordReader, String> {
        let f = field(name).ok_or_else(|| format!("no `{name}` field"))?;
        let off = f.offset as usize;
        match NumericType::try_from(f.r#type) {
            Ok(NumericType::Float32) if off + 4 <= stride => Ok(Box::new(move |p: &[u8]| {
                f32::from_le_bytes([p[off], p[off + 1], p[off + 2], p[off + 3]])
            })),
            Ok(NumericType::Float64) if off + 8 <= stride => Ok(Box::new(move |p: &[u8]| {
                let mut b = [0; 8];
                b.copy_from_slice(&p[off..off + 8]);
                f64::from_le_bytes(b) as f32
            })),
            _ => Err(format!(
                "field `{name}` is not float32/float64 inside the {stride}-byte stride"
            )),
        }
    };
    let (x, y, z) = (coord("x")?, coord("y")?, coord("z")?);
    let colour_offsets = ["red", "green", "blue"].map(|c| {
        field(c)
            .filter(|f| f.r#type == NumericType::Uint8 as i32 && (f.offset as usize) < stride)
            .map(|f| f.offset as usize)
    });
    let mut points = Vec::with_capacity(n);
    for p in m.data.chunks_exact(stride) {
        points.push(Point3::new(x(p), y(p), z(p)));
    }
    let rgb = match colour_offsets {
        [Some(r), Some(g), Some(b)] => Some(
            m.data
                .chunks_exact(stride)
                .map(|p| [p[r], p[g], p[b]])
                .collect(),
        ),
        _ => None,
    };
    Ok((points, rgb))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic;
    use nalgebra::Matrix6;

    fn bridge_scene() -> BridgeScene {
        BridgeScene::new(&DigitalTwin::mockup().expect("twin"), 2.0).expect("scene")
    }

    fn ingest(scene: &mut BridgeScene, sample: &spirit_core::msg::RawSample) -> Vec<ServerMessage> {
        let suffix = sample.key.strip_prefix("spirit/demo/").expect("demo key");
        scene
            .ingest(suffix, sample.schema.as_deref(), &sample.payload)
            .expect("ingested")
            .into_iter()
            .map(|(_, m)| m)
            .collect()
    }

    fn published(stamp_ns: i64, estimate_stamp_ns: i64, valid: bool) -> SceneContent {
        let partition = Isometry3::translation(1.2, -0.4, 0.9);
        let target = Isometry3::translation(1.25, -0.4, 1.0);
        let cov = Matrix6::from_diagonal(&nalgebra::Vector6::new(
            4e-6, 1e-6, 9e-6, 1e-4, 4e-4, 2.5e-5,
        ));
        SceneContent::of(
            stamp_ns,
            estimate_stamp_ns,
            partition,
            target,
            valid.then_some(&cov),
            3.0,
        )
    }

    #[test]
    fn the_scene_topic_places_the_target_and_the_glyphs_at_the_bridges_sigma() {
        let mut scene = bridge_scene();
        let t = 1_700_000_000_000_000_000;
        ingest(&mut scene, &synthetic::robot_sample("demo", t));
        let content = published(t + 1_000_000, t, true);
        let out = ingest(&mut scene, &synthetic::scene_sample("demo", &content));
        let poses = out
            .iter()
            .find_map(|m| match m {
                ServerMessage::Poses(p) => Some(p.clone()),
                _ => None,
            })
            .expect("poses");
        let target = poses
            .iter()
            .find(|(id, _)| *id == PoseId::FixtureTarget)
            .expect("target")
            .1;
        assert!(
            (target.translation.vector - content.fixture_target.translation.vector).norm() < 1e-12
        );
        let Some(ServerMessage::Ellipsoids { items, .. }) = out
            .iter()
            .find(|m| matches!(m, ServerMessage::Ellipsoids { .. }))
        else {
            panic!("no glyphs");
        };
        let glyphs = content.glyphs.as_ref().expect("glyphs");
        // Drawn at the bridge's 2 σ from the topic's 3 σ.
        let translation = items
            .iter()
            .find(|e| e.id == EllipsoidId::Translation)
            .expect("translation glyph");
        assert!((translation.radii_m - glyphs.translation.radii_m * (2.0 / 3.0)).norm() < 1e-12);
        // The topic saying Σ is not valid clears them.
        let out = ingest(
            &mut scene,
            &synthetic::scene_sample("demo", &published(t + 2_000_000, t, false)),
        );
        assert!(
            out.iter()
                .any(|m| matches!(m, ServerMessage::Ellipsoids { items, .. } if items.is_empty()))
        );
        assert!(scene.current_scene().is_some());
    }

    #[test]
    fn a_scene_behind_the_newest_estimate_by_a_second_is_not_used() {
        let mut scene = bridge_scene();
        let t = 1_700_000_000_000_000_000;
        scene.scene = Some(published(t, t, true));
        assert!(scene.current_scene().is_some());
        let estimate = |stamp_ns| ReceivedEstimate {
            input: spirit_core::authority::EstimateInput {
                stamp_ns,
                mode: TaskMode::GraspValve,
                covariance: Matrix6::identity() * 1e-6,
                perception_error: None,
            },
            partition_from_sensor: Isometry3::identity(),
            method: "test".into(),
            latency_ns: 0,
        };
        // An estimate newer than the scene's by less than a second: still current; by more: not.
        scene.estimate = Some(estimate(t + 900_000_000));
        assert!(scene.current_scene().is_some());
        scene.estimate = Some(estimate(t + 1_100_000_000));
        assert!(
            scene.current_scene().is_none(),
            "a stopped authority node's scene goes stale"
        );
    }
}

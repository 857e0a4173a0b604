//! Bounded, seeded mutation fuzzing of every decoder that reads bytes from outside the process
//! (issue #15, item 17): PLY, `.spds` datasets, MCAP recordings (the reader and `recover`),
//! `sensor/points` clouds, learned experts' model files, ROS 2 CDR messages (PointCloud2, TFMessage,
//! poses), and each protobuf message the authority node takes, decoded, converted and fed to the control
//! loop. Each target runs mutations of real, valid inputs for a time budget
//! (`SPIRIT_FUZZ_SECS`, default 3 s per target) and fails on a panic, a case slower than 2 s
//! (a hang), a broken invariant (the control loop: a finite, saturated wrench and α in [½, 1]),
//! or a case whose peak heap exceeds 2 × its input size + 8 MiB (a decoder that believes a
//! length it read) — for MCAP, + the 64 MiB a compressed chunk may legitimately inflate to
//! (`MAX_RECORD_BYTES`: compression ratio is not bounded by the input's size). The figures are printed (`--nocapture`) for BENCHMARKS.md.
//!
//! One test runs the targets in turn: the heap is counted per thread, and the figures are one
//! table.

// The one unsafe code in the workspace: a global allocator that forwards to `System` and counts
// bytes, so that "a decoder reserves what a hostile length asks for" is measured, not guessed.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::time::Duration;

use foxglove::messages::PointCloud as FoxgloveCloud;
use nalgebra::{Isometry3, Matrix6, Vector3};
use prost::Message as _;
use spirit_core::authority::{ALPHA_ASSIST, ALPHA_TELEOP, PedalRequest, Twist6};
use spirit_core::cloud::ply::{PlyData, PlyFormat, parse_ply, to_ply_bytes};
use spirit_core::control::{ControlInputs, ControlLoop};
use spirit_core::dataset::{DatasetParams, build_mode, format};
use spirit_core::eval::BetaCalibration;
use spirit_core::fuzz::{FuzzReport, fuzz};
use spirit_core::msg::cloud::{cloud_from_foxglove, cloud_to_foxglove};
use spirit_core::msg::convert::{
    EstimateFields, ReceivedEstimate, estimate_from_wire, estimate_to_wire, haptic_state_from_wire,
    haptic_state_to_wire, pedal_from_wire, pedal_to_wire, robot_state_from_wire,
    robot_state_to_wire,
};
use spirit_core::msg::v1;
use spirit_core::record::{Recorder, RecorderOptions, read_messages, recover};
use spirit_core::ros2::msgs as ros2_msgs;
use spirit_core::runtime::DemoSetup;
use spirit_core::sim::{HapticSnapshot, RobotSnapshot};
use spirit_core::task_mode::TaskMode;
use spirit_core::twin::DigitalTwin;

/// Counts this thread's live heap bytes and their peak, so a case's peak is its own.
struct CountingAlloc;

thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

fn add(n: isize) {
    // `try_with`: the allocator also runs while thread-locals are torn down.
    let _ = LIVE.try_with(|l| {
        let v = l.get() + n;
        l.set(v);
        let _ = PEAK.try_with(|p| p.set(p.get().max(v)));
    });
}

// SAFETY: every call forwards to the system allocator unchanged; the counters only observe.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        add(layout.size() as isize);
        // SAFETY: the caller's layout, passed through.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        add(-(layout.size() as isize));
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        add(layout.size() as isize);
        // SAFETY: as `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        add(new_size as isize - layout.size() as isize);
        // SAFETY: `ptr` came from `System` with `layout`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

/// Runs `f` and returns its result and the peak heap (bytes) it added above what was live.
fn peak_of<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let base = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(base));
    let out = f();
    let peak = PEAK.with(Cell::get) - base;
    (out, peak.max(0) as usize)
}

const MEMORY_SLACK: usize = 8 << 20;

/// One target: `decode` returns whether it accepted the input, or a broken invariant; the
/// memory bound is checked around it.
fn run(
    name: &str,
    corpus: &[Vec<u8>],
    seed: u64,
    slack: usize,
    mut decode: impl FnMut(&[u8]) -> Result<bool, String>,
) -> (FuzzReport, usize) {
    let mut worst_peak = 0usize;
    let report = fuzz(
        name,
        corpus,
        seed,
        spirit_core::fuzz::budget_from_env(Duration::from_secs(3)),
        u64::MAX,
        Duration::from_secs(2),
        |case| {
            let (r, peak) = peak_of(|| decode(case));
            worst_peak = worst_peak.max(peak);
            if peak > 2 * case.len() + slack {
                return Err(format!(
                    "peak heap {peak} B for a {} B input (bound 2 × input + {slack})",
                    case.len()
                ));
            }
            r
        },
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert!(report.cases > 0, "{name}: no case ran");
    (report, worst_peak)
}

/// GP training points kept in the fuzzed model file.
const KEPT_ROWS: usize = 8;

fn small_model_file() -> Vec<u8> {
    use safetensors::tensor::{SafeTensors, TensorView};
    let bytes = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../assets/models/grasp_valve.safetensors"
    ))
    .expect("the shipped expert");
    let st = SafeTensors::deserialize(&bytes).expect("safetensors");
    let (_, meta) = SafeTensors::read_metadata(&bytes).expect("metadata");
    let metadata = meta.metadata().clone();
    let mut tensors: Vec<(String, TensorView<'_>)> = Vec::new();
    for (name, view) in st.tensors() {
        let view = if name == "gp.train_global" {
            let cols = view.shape()[1];
            let row_bytes = cols * 8;
            TensorView::new(
                view.dtype(),
                vec![KEPT_ROWS, cols],
                &view.data()[..KEPT_ROWS * row_bytes],
            )
            .expect("a smaller GP")
        } else {
            view
        };
        tensors.push((name, view));
    }
    safetensors::serialize(tensors, metadata).expect("serialize")
}

fn ply_corpus() -> Vec<Vec<u8>> {
    let twin = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../assets/twin/valve.ply"
    ))
    .expect("the twin's valve mesh");
    let cloud = PlyData {
        points: (0..40)
            .map(|i| nalgebra::Point3::new(f64::from(i) * 0.1, 0.5, -1.0))
            .collect(),
        normals: Some(vec![Vector3::z(); 40]),
        colors: Some(vec![[10, 200, 30]; 40]),
        ..PlyData::default()
    };
    vec![
        to_ply_bytes(&cloud, PlyFormat::Ascii),
        to_ply_bytes(&cloud, PlyFormat::BinaryLittleEndian),
        twin,
    ]
}

fn dataset_corpus() -> Vec<Vec<u8>> {
    let twin = DigitalTwin::mockup().expect("twin");
    let bvh = twin.bvh().expect("bvh");
    let dense = twin.sample_cloud(spirit_core::eval::registration::TWIN_DENSITY_PER_M2, 1);
    let index = spirit_core::cloud::SpatialIndex::build(dense.points());
    let mut params = DatasetParams::default();
    params.views.count = 3;
    params.views.seed = 5;
    params.validation_every = 2;
    let data = build_mode(&twin, &bvh, &index, TaskMode::GraspValve, &params).expect("dataset");
    vec![format::encode(&data).expect("encode")]
}

fn estimate(stamp_ns: i64) -> v1::Estimate {
    estimate_to_wire(&EstimateFields {
        stamp_ns,
        frame_id: "grasp_valve",
        mode: TaskMode::GraspValve,
        target_from_sensor: Isometry3::translation(0.1, 0.0, 1.0),
        covariance: Matrix6::identity() * 1e-7,
        method: "ransac+icp",
        latency_ns: 10_000_000,
        error: None,
    })
}

fn mcap_corpus() -> Vec<Vec<u8>> {
    [true, false]
        .into_iter()
        .map(|compress| {
            let options = RecorderOptions {
                chunk_size: 1024,
                compress,
                ..RecorderOptions::default()
            };
            let mut rec =
                Recorder::new(std::io::Cursor::new(Vec::new()), options).expect("recorder");
            let ch = rec
                .spirit_channel::<v1::Estimate>("spirit/f/perception/estimate")
                .expect("channel");
            for k in 0..40 {
                let stamp = 1_765_000_000_000_000_000 + k * 1_000_000;
                rec.write(ch, stamp, stamp, &estimate(stamp).encode_to_vec())
                    .expect("write");
            }
            rec.finish().expect("finish").into_inner()
        })
        .collect()
}

#[test]
fn fuzz_every_decoder_within_its_budget() {
    let mut table = Vec::new();

    table.push(run("ply", &ply_corpus(), 1, MEMORY_SLACK, |b| {
        Ok(parse_ply(b).is_ok())
    }));

    table.push(run("spds", &dataset_corpus(), 2, MEMORY_SLACK, |b| {
        Ok(format::decode(b).is_ok())
    }));

    let mcap = mcap_corpus();
    let mcap_slack = MEMORY_SLACK + spirit_core::record::MAX_RECORD_BYTES;
    table.push(run("mcap read", &mcap, 3, mcap_slack, |b| {
        let mut ok = true;
        for m in read_messages(b, false) {
            ok &= m.is_ok();
        }
        Ok(ok)
    }));
    table.push(run("mcap recover", &mcap, 4, mcap_slack, |b| {
        Ok(recover(b).is_ok())
    }));

    // `sensor/points` as perception receives it.
    let cloud = spirit_core::cloud::PointCloud::new(
        "sensor",
        (0..200)
            .map(|i| nalgebra::Point3::new(f64::from(i) * 0.01, -0.5, 2.0))
            .collect(),
    );
    let clouds = vec![cloud_to_foxglove(&cloud).encode_to_vec()];
    table.push(run("foxglove.PointCloud", &clouds, 6, MEMORY_SLACK, |b| {
        Ok(FoxgloveCloud::decode(b)
            .ok()
            .and_then(|m| cloud_from_foxglove(&m).ok())
            .is_some())
    }));

    // The authority: every message it subscribes to, decoded from mutated bytes, converted
    // as the node converts it, and fed to a real control loop. Whatever arrives, the command
    // stays finite and within its limits, and α within [½, 1].
    let cal: BetaCalibration =
        serde_json::from_str(include_str!("../../assets/authority/beta.json")).expect("β");
    let setup = DemoSetup::new(
        DigitalTwin::mockup().expect("twin"),
        cal.betas().expect("β"),
    )
    .expect("setup");
    let limits = setup.control.limits;
    let mut control =
        ControlLoop::new(setup.control.clone(), setup.world_from_partition).expect("loop");
    let now0: i64 = 1_765_000_000_000_000_000;
    let robot = RobotSnapshot {
        stamp_ns: now0,
        world_from_tool: Isometry3::translation(0.5, -1.5, 1.5),
        twist: Twist6::zeros(),
        base_offset_m: Vector3::zeros(),
        mode: Some(TaskMode::GraspValve),
        valve_angle_rad: 0.0,
        holding: false,
        world_from_sensor: Isometry3::translation(0.5, -1.5, 2.0),
        task_goal: None,
    };
    let hand = HapticSnapshot {
        stamp_ns: now0,
        world_from_hand: Isometry3::translation(0.0, 0.0, 0.3),
        twist: Twist6::zeros(),
    };
    // Tag each corpus entry with its type in the first byte (never mutated away: the
    // mutations apply to the message bytes after it).
    let mut corpus = Vec::new();
    for (tag, bytes) in [
        (0u8, estimate(now0).encode_to_vec()),
        (1, robot_state_to_wire(&robot).encode_to_vec()),
        (2, haptic_state_to_wire(&hand).encode_to_vec()),
        (
            3,
            pedal_to_wire(now0, PedalRequest::ForceAssist, true).encode_to_vec(),
        ),
    ] {
        let mut v = vec![tag];
        v.extend(bytes);
        corpus.push(v);
    }
    let mut tick = 0i64;
    let mut held_estimate: Option<ReceivedEstimate> = None;
    let mut held_robot = Some(robot.clone());
    let mut held_pedal = None;
    table.push(run(
        "protobuf → authority",
        &corpus,
        5,
        MEMORY_SLACK,
        |case| {
            let Some((&tag, body)) = case.split_first() else {
                return Ok(false);
            };
            tick += 1;
            let now = now0 + tick * 1_000_000;
            let accepted = match tag % 4 {
                0 => v1::Estimate::decode(body)
                    .ok()
                    .and_then(|m| estimate_from_wire(&m).ok())
                    .map(|received| held_estimate = Some(received))
                    .is_some(),
                1 => v1::RobotState::decode(body)
                    .ok()
                    .and_then(|m| robot_state_from_wire(&m).ok())
                    .map(|r| held_robot = Some(r))
                    .is_some(),
                2 => v1::HapticState::decode(body)
                    .ok()
                    .and_then(|m| haptic_state_from_wire(&m).ok())
                    .is_some_and(|h| control.haptic(h, now).is_ok()),
                _ => v1::Pedal::decode(body)
                    .ok()
                    .and_then(|m| pedal_from_wire(&m).ok())
                    .map(|p| held_pedal = Some(p))
                    .is_some(),
            };
            let out = control.tick(&ControlInputs {
                now_ns: now,
                estimate: held_estimate.as_ref(),
                robot: held_robot.as_ref(),
                pedal: held_pedal,
                fixture_disturbance_m: Vector3::zeros(),
                newest_frame_ns: None,
            });
            let alpha = out.decision.alpha;
            if !(ALPHA_ASSIST..=ALPHA_TELEOP).contains(&alpha) {
                return Err(format!("α = {alpha}"));
            }
            if !out.wrench.iter().all(|v| v.is_finite()) {
                return Err(format!("wrench not finite: {:?}", out.wrench));
            }
            let (f, t) = (
                out.wrench.fixed_rows::<3>(0).norm(),
                out.wrench.fixed_rows::<3>(3).norm(),
            );
            if f > limits.max_force_n * (1.0 + 1e-9) || t > limits.max_torque_nm * (1.0 + 1e-9) {
                return Err(format!("wrench beyond its limits: {f} N, {t} N·m"));
            }
            Ok(accepted)
        },
    ));

    // A learned expert's model file (`--models`): the shipped grasp_valve expert with its GP
    // cut to its first 8 training points, so that a case that decodes (rebuilding the GP
    // posterior) takes milliseconds, not the full file's seconds in a debug build.
    let models = vec![small_model_file()];
    assert!(
        spirit_core::learned::model_file::decode(&models[0]).is_ok(),
        "the seed model file decodes"
    );
    table.push(run("model file", &models, 7, MEMORY_SLACK, |b| {
        Ok(spirit_core::learned::model_file::decode(b).is_ok())
    }));

    // ROS 2 in (issue #17): PointCloud2, TFMessage, PoseWithCovarianceStamped and PoseStamped
    // CDR, tagged like the authority's corpus.
    let header = ros2_msgs::Header {
        stamp_ns: 1_765_000_000_000_000_000,
        frame_id: "camera_link".into(),
    };
    let pose = Isometry3::translation(0.5, -1.5, 2.0);
    let mut ros2 = Vec::new();
    for (tag, bytes) in [
        (0u8, ros2_msgs::encode_point_cloud2(&header, cloud.points())),
        (
            1,
            ros2_msgs::encode_tf_message(&[ros2_msgs::TransformStamped {
                header: header.clone(),
                child_frame_id: "tool0".into(),
                parent_from_child: pose,
            }]),
        ),
        (
            2,
            ros2_msgs::PoseWithCovarianceStamped {
                header: header.clone(),
                pose,
                covariance: Matrix6::identity() * 1e-4,
            }
            .encode(),
        ),
        (
            3,
            ros2_msgs::PoseStamped {
                header: header.clone(),
                pose,
            }
            .encode(),
        ),
    ] {
        let mut v = vec![tag];
        v.extend(bytes);
        ros2.push(v);
    }
    table.push(run("ROS 2 CDR", &ros2, 8, MEMORY_SLACK, |case| {
        let Some((&tag, body)) = case.split_first() else {
            return Ok(false);
        };
        Ok(match tag % 4 {
            0 => ros2_msgs::decode_point_cloud2(body).is_ok(),
            1 => ros2_msgs::decode_tf_message(body).is_ok(),
            2 => ros2_msgs::PoseWithCovarianceStamped::decode(body).is_ok(),
            _ => ros2_msgs::PoseStamped::decode(body).is_ok(),
        })
    }));

    println!("| target | cases | accepted | slowest case (ms) | worst peak heap (KiB) |");
    for (r, peak) in &table {
        println!(
            "| {} | {} | {} | {:.2} | {:.0} |",
            r.target,
            r.cases,
            r.accepted,
            r.slowest_case_ms,
            *peak as f64 / 1024.0
        );
    }
}

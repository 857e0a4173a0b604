//! `spirit twin export|views|sample`.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use spirit_core::cloud::SpatialIndex;
use spirit_core::cloud::ply::{PlyFormat, write_cloud};
use spirit_core::eval::registration::TWIN_DENSITY_PER_M2;
use spirit_core::twin::mesh_io::export_twin;
use spirit_core::twin::{
    DepthCamera, DepthNoise, OodParams, PinholeIntrinsics, TaskMode, ViewSamplingParams,
    corrupt_ood, sample_views,
};

use super::{TwinSource, row_major};

#[derive(Debug, clap::Subcommand)]
pub enum TwinCommand {
    /// Write the twin's meshes (binary PLY, one per part) and twin.json into a directory.
    Export {
        /// Output directory.
        #[arg(long, default_value = "assets/twin")]
        out: PathBuf,
        #[command(flatten)]
        twin: TwinSource,
    },
    /// Sample the viewpoints of task modes and write them as JSON.
    Views {
        /// Task mode (all four if omitted).
        #[arg(long, value_enum)]
        mode: Option<TaskMode>,
        #[command(flatten)]
        views: ViewArgs,
        /// Write to this file instead of standard output.
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        twin: TwinSource,
    },
    /// Render one view: source.ply (sensor frame), target.ply (the mode's partition, partition
    /// frame), twin.ply (whole twin, world frame), ground_truth.json and init files.
    Sample {
        /// Task mode.
        #[arg(long, value_enum)]
        mode: TaskMode,
        /// View index within the mode's view set.
        #[arg(long, default_value_t = 0)]
        view: usize,
        #[command(flatten)]
        views: ViewArgs,
        #[command(flatten)]
        camera: CameraArgs,
        /// Apply the paper's OOD corruption to the source cloud.
        #[arg(long)]
        ood: bool,
        /// Output directory.
        #[arg(long, default_value = "sample")]
        out: PathBuf,
        /// Also write ASCII PLY instead of binary.
        #[arg(long)]
        ascii: bool,
        #[command(flatten)]
        twin: TwinSource,
    },
}

/// Viewpoint sampling flags (paper §V-A defaults).
#[derive(Debug, Clone, clap::Args)]
pub struct ViewArgs {
    /// Views per mode.
    #[arg(long, default_value_t = 1200)]
    count: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Spread of the camera position around the key view (m, per axis).
    #[arg(long, default_value_t = 0.2)]
    position_std: f64,
}

impl ViewArgs {
    pub(crate) fn params(&self) -> ViewSamplingParams {
        ViewSamplingParams {
            count: self.count,
            seed: self.seed,
            position_std_m: self.position_std,
            ..ViewSamplingParams::default()
        }
    }
}

/// Depth camera flags.
#[derive(Debug, Clone, clap::Args)]
pub struct CameraArgs {
    /// Image width (px).
    #[arg(long, default_value_t = 160)]
    width: u32,
    /// Image height (px).
    #[arg(long, default_value_t = 120)]
    height: u32,
    /// Horizontal field of view (deg).
    #[arg(long, default_value_t = 60.0)]
    hfov_deg: f64,
    /// Farthest valid depth (m).
    #[arg(long, default_value_t = 2.5)]
    max_depth: f64,
    /// Disable depth noise and dropout.
    #[arg(long)]
    no_noise: bool,
}

impl CameraArgs {
    /// The camera these flags describe.
    pub fn camera(&self) -> DepthCamera {
        DepthCamera {
            intrinsics: PinholeIntrinsics::from_fov(
                self.width,
                self.height,
                self.hfov_deg.to_radians(),
            ),
            max_depth_m: self.max_depth,
            noise: if self.no_noise {
                DepthNoise::NONE
            } else {
                DepthNoise::KINECT_LIKE
            },
            ..DepthCamera::default()
        }
    }
}

pub fn run(cmd: TwinCommand) -> anyhow::Result<()> {
    match cmd {
        TwinCommand::Export { out, twin } => {
            let twin = twin.load()?;
            let written = export_twin(&twin, &out)?;
            for p in written {
                println!("{}", p.display());
            }
            Ok(())
        }
        TwinCommand::Views {
            mode,
            views,
            out,
            twin,
        } => {
            let twin = twin.load()?;
            let index = SpatialIndex::build(twin.sample_cloud(TWIN_DENSITY_PER_M2, 1).points());
            let modes = mode.map_or_else(|| TaskMode::ALL.to_vec(), |m| vec![m]);
            let mut sets = Vec::new();
            for m in modes {
                let set = sample_views(twin.partition(m), &index, &views.params())?;
                let list: Vec<_> = set
                    .views
                    .iter()
                    .zip(&set.splits)
                    .enumerate()
                    .map(|(i, (v, s))| serde_json::json!({ "index": i, "split": s, "world_from_sensor": row_major(v) }))
                    .collect();
                sets.push(serde_json::json!({ "mode": m, "views": list }));
            }
            let json = serde_json::json!({ "seed": views.seed, "count": views.count, "position_std_m": views.position_std, "modes": sets });
            let text = serde_json::to_string_pretty(&json)?;
            match out {
                Some(path) => std::fs::write(&path, text)
                    .with_context(|| format!("writing {}", path.display()))?,
                None => println!("{text}"),
            }
            Ok(())
        }
        TwinCommand::Sample {
            mode,
            view,
            views,
            camera,
            ood,
            out,
            ascii,
            twin,
        } => sample(
            &twin.load()?,
            mode,
            view,
            &views,
            &camera.camera(),
            ood,
            &out,
            ascii,
        ),
    }
}

#[allow(clippy::too_many_arguments)]
fn sample(
    twin: &spirit_core::twin::DigitalTwin,
    mode: TaskMode,
    view: usize,
    views: &ViewArgs,
    camera: &DepthCamera,
    ood: bool,
    out: &Path,
    ascii: bool,
) -> anyhow::Result<()> {
    let dense = twin.sample_cloud(TWIN_DENSITY_PER_M2, 1);
    let index = SpatialIndex::build(dense.points());
    let set = sample_views(twin.partition(mode), &index, &views.params())?;
    let Some(world_from_sensor) = set.views.get(view).copied() else {
        bail!(
            "--view {view} is out of range: mode {mode} has {} views (--count)",
            set.views.len()
        );
    };
    let seed = spirit_core::seed::for_index(views.seed, view as u64);
    let bvh = twin.bvh()?;
    let mut source = camera.capture(&bvh, &world_from_sensor, seed)?;
    if ood {
        source = corrupt_ood(&source, &OodParams::default(), seed ^ 0x55);
    }
    if source.is_empty() {
        bail!(
            "view {view} of {mode} sees nothing within {} m",
            camera.max_depth_m
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let format = if ascii {
        PlyFormat::Ascii
    } else {
        PlyFormat::BinaryLittleEndian
    };
    let partition = twin.partition(mode);
    let target = twin.partition_cloud(mode, &bvh)?;
    write_cloud(&out.join("source.ply"), &source, format)?;
    write_cloud(&out.join("target.ply"), &target, format)?;
    write_cloud(&out.join("twin.ply"), &dense, format)?;
    let partition_from_sensor = partition.world_from_partition.inverse() * world_from_sensor;
    let truth = serde_json::json!({
        "mode": mode,
        "view": view,
        "split": set.splits[view],
        "seed": views.seed,
        "ood": ood,
        "source_points": source.len(),
        "target_points": target.len(),
        "world_from_sensor": row_major(&world_from_sensor),
        "world_from_partition": row_major(&partition.world_from_partition),
        "partition_from_sensor": row_major(&partition_from_sensor),
        "note": "register source.ply onto target.ply: the answer is partition_from_sensor; onto twin.ply: world_from_sensor",
    });
    std::fs::write(
        out.join("ground_truth.json"),
        serde_json::to_string_pretty(&truth)?,
    )?;
    let as_text = |p: &nalgebra::Isometry3<f64>| {
        row_major(p)
            .chunks(4)
            .map(|r| {
                r.iter()
                    .map(|v| format!("{v:.9}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .collect::<Vec<_>>()
            .join("\n")
            + "\n"
    };
    std::fs::write(
        out.join("partition_from_sensor.txt"),
        as_text(&partition_from_sensor),
    )?;
    std::fs::write(
        out.join("world_from_sensor.txt"),
        as_text(&world_from_sensor),
    )?;
    println!(
        "{}: {mode} view {view} ({:?}), source {} points, target {} points{}",
        out.display(),
        set.splits[view],
        source.len(),
        target.len(),
        if ood { ", OOD-corrupted" } else { "" }
    );
    Ok(())
}

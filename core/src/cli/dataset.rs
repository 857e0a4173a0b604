//! `spirit dataset`: writes the learned registration's data, one versioned file per task mode
//! (format: `spirit_core::dataset::format`).

use std::path::PathBuf;

use anyhow::Context as _;
use spirit_core::cloud::SpatialIndex;
use spirit_core::dataset::{DatasetParams, build_mode, format};
use spirit_core::eval::registration::TWIN_DENSITY_PER_M2;
use spirit_core::twin::TaskMode;

use super::TwinSource;
use super::twin::{CameraArgs, ViewArgs};

#[derive(Debug, clap::Args)]
pub struct DatasetArgs {
    /// Output folder: `<mode>.spds` per mode and `dataset.json` (what was written).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// One mode only (default: all four).
    #[arg(long, value_enum)]
    mode: Option<TaskMode>,
    #[command(flatten)]
    views: ViewArgs,
    /// Every k-th training view goes to the validation slice.
    #[arg(long, default_value_t = 10)]
    validation_every: usize,
    /// Voxel size the clouds are stored at (m).
    #[arg(long, default_value_t = 0.05)]
    voxel: f64,
    #[command(flatten)]
    camera: CameraArgs,
    #[command(flatten)]
    twin: TwinSource,
}

pub fn run(args: &DatasetArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.voxel.is_finite() && args.voxel > 0.0,
        "--voxel must be a positive number of metres, got {}",
        args.voxel
    );
    let twin = args.twin.load()?;
    let bvh = twin.bvh()?;
    let dense = twin.sample_cloud(TWIN_DENSITY_PER_M2, 1);
    let index = SpatialIndex::build(dense.points());
    let params = DatasetParams {
        views: args.views.params(),
        validation_every: args.validation_every,
        voxel_m: args.voxel,
        camera: args.camera.camera(),
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let modes: Vec<TaskMode> = args
        .mode
        .map_or_else(|| TaskMode::ALL.to_vec(), |m| vec![m]);
    let bar = super::progress_bar(modes.len() as u64, "modes");
    let mut written = Vec::new();
    for mode in modes {
        bar.set_message(format!("{mode}: rendering {} views", params.views.count));
        let data = build_mode(&twin, &bvh, &index, mode, &params)?;
        let bytes = format::encode(&data)?;
        let path = args.out.join(format!("{mode}.spds"));
        std::fs::write(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
        written.push(serde_json::json!({
            "mode": mode,
            "file": path.file_name().map(|f| f.to_string_lossy().into_owned()),
            "bytes": bytes.len(),
            "counts": { "train": data.header.counts[0], "validation": data.header.counts[1], "test": data.header.counts[2] },
            "points": data.samples.iter().map(|s| s.points_in_sensor.len()).sum::<usize>(),
        }));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = serde_json::json!({
        "format_version": format::FORMAT_VERSION,
        "params": params,
        "modes": written,
    });
    let path = args.out.join("dataset.json");
    std::fs::write(&path, serde_json::to_vec_pretty(&summary)?)
        .with_context(|| format!("writing {}", path.display()))?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}

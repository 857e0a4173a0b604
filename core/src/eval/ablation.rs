//! The paper's ablation (Fig. 4, §V-A) on this machine: every registration method and every
//! uncertainty method, on in-distribution test views and on the same views OOD-corrupted.
//!
//! Each method yields, per view, an error vector δ (DESIGN §2, estimate → truth) and a Σ; every
//! metric is computed from those records alone ([`summarize`]), so the `--dump` of the records
//! reproduces the table. Deterministic methods get the fixed isotropic Σ fitted by NLL on the
//! calibration (validation) views of the same mode.

use std::time::Instant;

use nalgebra::{DMatrix, DVector, Isometry3, Matrix6, Point3, Vector6};

use crate::cloud::PointCloud;
use crate::dataset::{ModeDataset, Split};
use crate::learned::inlier::{InlierHead, InlierParams, InlierView, inlier_labels};
use crate::learned::input::{correspondences_prepared, prepare_source};
use crate::learned::network::OUTPUT_DIM;
use crate::learned::refinement::refine_with_icp;
use crate::learned::views::{sample_cloud, view_inputs};
use crate::learned::{Expert, UncertaintyKind};
use crate::lie::{Covariance6, pose_error};
use crate::registration::CloudRole;
use crate::registration::pipeline::{
    Method, PipelineParams, PreparedCloud, StageTimings, register_prepared,
};
use crate::task_mode::TaskMode;
use crate::twin::OodParams;
use crate::uncertainty::evidential::{EvidentialHead, EvidentialParams};
use crate::uncertainty::isotropic::fit_isotropic;
use crate::uncertainty::metrics::{auroc, coverage};

/// A method of the ablation, with the paper's two-letter names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum AblationMethod {
    /// RANSAC on FPFH against the whole twin.
    RG,
    /// Fast Global Registration against the whole twin.
    FG,
    /// RANSAC against the mode's partition.
    RP,
    /// FGR against the partition.
    FP,
    /// Partitioned RANSAC + point-to-plane ICP with the geometric covariance σ̂²H⁻¹ (beyond the
    /// paper: the learning-free uncertainty baseline).
    #[serde(rename = "RP+ICP-geo")]
    RpIcpGeometric,
    /// Learned inlier weights on the regressor's frozen encoder + weighted Procrustes (deep
    /// global registration style, [`crate::learned::inlier`]), fitted on the training views,
    /// with a fixed isotropic Σ.
    GR,
    /// The regressor with a fixed isotropic Σ.
    RT,
    /// The regressor refined by point-to-plane ICP (paper §IV-A, "optionally"), fixed isotropic Σ.
    #[serde(rename = "RT+ICP")]
    RtIcp,
    /// Deep evidential regression: a Normal-Inverse-Gamma head with the evidential loss on the
    /// regressor's frozen backbone (its last hidden layer), fitted on the training views.
    EL,
    /// The regressor with split-conformal per-output variances.
    CP,
    /// The regressor with the NTK GP, epistemic + σ_n² only (c(x,x) ablated).
    #[serde(rename = "GP-homo")]
    GpHomoscedastic,
    /// The regressor with the NTK GP, epistemic + σ_n² + c(x,x): the paper's method.
    GP,
    /// Beyond the paper: the regressor refined by ICP with Σ = a Σ_GP + b Σ_ICP, the expert's
    /// calibrated combination ([`crate::learned::refinement`]): what the mixture reports with
    /// its ICP refinement on. Fails on every view when the expert has no such calibration.
    #[serde(rename = "GP+ICP")]
    GpIcp,
}

impl AblationMethod {
    /// Table order.
    pub const ALL: [Self; 13] = [
        Self::RG,
        Self::FG,
        Self::RP,
        Self::FP,
        Self::RpIcpGeometric,
        Self::GR,
        Self::RT,
        Self::RtIcp,
        Self::EL,
        Self::CP,
        Self::GpHomoscedastic,
        Self::GP,
        Self::GpIcp,
    ];

    /// The label in tables and dumps.
    pub fn label(self) -> &'static str {
        match self {
            Self::RG => "RG",
            Self::FG => "FG",
            Self::RP => "RP",
            Self::FP => "FP",
            Self::RpIcpGeometric => "RP+ICP-geo",
            Self::GR => "GR",
            Self::RT => "RT",
            Self::RtIcp => "RT+ICP",
            Self::EL => "EL",
            Self::CP => "CP",
            Self::GpHomoscedastic => "GP-homo",
            Self::GP => "GP",
            Self::GpIcp => "GP+ICP",
        }
    }

    fn classical(self) -> Option<(Method, bool)> {
        match self {
            Self::RG => Some((Method::Ransac, false)),
            Self::FG => Some((Method::Fgr, false)),
            Self::RP => Some((Method::Ransac, true)),
            Self::FP => Some((Method::Fgr, true)),
            Self::RpIcpGeometric => Some((Method::RansacIcp, true)),
            _ => None,
        }
    }

    /// Whether the method starts from the regressor's estimate (RT, RT+ICP, EL, CP, GP-homo, GP,
    /// GP+ICP): what an [`AblationParams::uncertainty_only`] run keeps.
    pub fn shares_the_regressor(self) -> bool {
        self.classical().is_none() && self != Self::GR
    }
}

/// One method on one view: what `--dump` writes.
#[derive(Debug, Clone, serde::Serialize)]
pub struct AblationRecord {
    /// Method label.
    pub method: &'static str,
    /// `id` or `ood`.
    pub split: &'static str,
    /// Task mode.
    pub mode: TaskMode,
    /// Sample index in the mode's dataset.
    pub sample: usize,
    /// δ = pose_error(estimate, truth), `[δt (m); δω (rad)]`; `None` when the method failed.
    pub error: Option<[f64; 6]>,
    /// Σ row-major (DESIGN §2); `None` when the method failed.
    pub covariance: Option<Vec<f64>>,
    /// Wall-clock time of the estimate with its Σ (ms).
    pub time_ms: f64,
}

/// The per-mode inputs of the ablation.
pub struct ModeSetup<'a> {
    /// The mode's data (validation views calibrate, test views evaluate).
    pub data: &'a ModeDataset,
    /// The mode's expert.
    pub expert: &'a Expert,
    /// The partition, prepared with FPFH at the pipeline's voxel.
    pub partition: &'a PreparedCloud,
    /// The whole twin, prepared (for RG, FG).
    pub global: &'a PreparedCloud,
    /// `world_from_partition` of the mode (global methods estimate `world_from_sensor`).
    pub world_from_partition: Isometry3<f64>,
}

/// How many views and which corruption.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct AblationParams {
    /// Test views per mode (each also run OOD-corrupted).
    pub test_views: usize,
    /// Calibration views per mode for the deterministic methods' isotropic Σ.
    pub calibration_views: usize,
    /// The OOD corruption.
    pub ood: OodParams,
    /// Seed of the corruption.
    pub seed: u64,
    /// The GR baseline's inlier head.
    pub inlier: InlierParams,
    /// Only the methods that share the regressor's estimate (RT, RT+ICP, EL, CP, GP-homo, GP,
    /// GP+ICP): the uncertainty comparison, without the registration baselines' cost.
    pub uncertainty_only: bool,
}

impl AblationParams {
    /// Whether this run evaluates `method` (all of them, or with [`Self::uncertainty_only`]
    /// those that share the regressor's estimate).
    pub fn runs(&self, method: AblationMethod) -> bool {
        !self.uncertainty_only || method.shares_the_regressor()
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn classical_estimate(
    setup: &ModeSetup<'_>,
    params: &PipelineParams,
    cloud: &PointCloud,
    method: Method,
    partitioned: bool,
) -> Option<(Isometry3<f64>, Option<Covariance6>)> {
    let mut timings = StageTimings::default();
    let source = PreparedCloud::prepare(
        cloud,
        CloudRole::Source,
        params,
        &Point3::origin(),
        true,
        &mut timings,
    )
    .ok()?;
    let target = if partitioned {
        setup.partition
    } else {
        setup.global
    };
    let out = register_prepared(&source, target, &Isometry3::identity(), method, params).ok()?;
    let pose = if partitioned {
        out.result.target_from_source
    } else {
        // Global methods estimate world_from_sensor; compare in the partition frame.
        setup.world_from_partition.inverse() * out.result.target_from_source
    };
    Some((pose, out.result.covariance))
}

/// The inlier head's inputs for raw correspondences: per row the normalised input and the last
/// encoder layer (7 + 80), and the view's pooled global feature (352).
fn gr_features(expert: &Expert, raw: &DMatrix<f64>) -> Option<(DMatrix<f64>, DVector<f64>)> {
    let f = expert.encoder_features(raw).ok()?;
    let (x, local) = (&f.normalised, &f.local);
    let (k, a, b) = (x.nrows(), x.ncols(), local.ncols());
    let rows = DMatrix::from_fn(
        k,
        a + b,
        |r, c| {
            if c < a { x[(r, c)] } else { local[(r, c - a)] }
        },
    );
    Some((rows, f.global))
}

fn indices(data: &ModeDataset, split: Split, n: usize) -> Vec<usize> {
    let all: Vec<usize> = (0..data.samples.len())
        .filter(|&i| data.samples[i].split == split)
        .collect();
    if all.len() <= n {
        return all;
    }
    (0..n).map(|k| all[k * all.len() / n]).collect()
}

/// Runs every method on one mode; `on_view` is called once per evaluated view (progress).
pub fn run_mode(
    setup: &ModeSetup<'_>,
    pipeline: &PipelineParams,
    params: &AblationParams,
    on_view: &mut dyn FnMut(),
) -> Vec<AblationRecord> {
    let mode = setup.data.header.mode;
    let expert = setup.expert;
    // Isotropic Σ of each classical method from its calibration errors (failures are left out:
    // they have no error to fit).
    let cal = indices(setup.data, Split::Validation, params.calibration_views);
    let mut isotropic = std::collections::HashMap::new();
    for m in AblationMethod::ALL {
        let Some((method, partitioned)) = m.classical() else {
            continue;
        };
        if m == AblationMethod::RpIcpGeometric || !params.runs(m) {
            continue;
        }
        let errors: Vec<Vector6<f64>> = cal
            .iter()
            .filter_map(|&i| {
                let (pose, _) = classical_estimate(
                    setup,
                    pipeline,
                    &sample_cloud(setup.data, i, None),
                    method,
                    partitioned,
                )?;
                Some(pose_error(
                    &pose,
                    &setup.data.samples[i].partition_from_sensor,
                ))
            })
            .collect();
        on_view();
        isotropic.insert(m, fit_isotropic(&errors));
    }
    let training_views = view_inputs(
        setup.data,
        setup.partition,
        &expert.input,
        &[Split::Train],
        None,
    );
    // The GR baseline's inlier head, on the expert's frozen encoder and the training views.
    let inlier_views: Vec<InlierView> = training_views
        .iter()
        .filter(|_| params.runs(AblationMethod::GR))
        .filter_map(|v| {
            let raw = v.raw.as_ref().ok()?;
            let (local, global) = gr_features(expert, raw)?;
            Some(InlierView {
                labels: inlier_labels(raw, &v.truth, params.inlier.inlier_threshold_m),
                local,
                global,
            })
        })
        .collect();
    let inliers = if params.runs(AblationMethod::GR) {
        InlierHead::fit(&inlier_views, &params.inlier)
    } else {
        None
    };
    on_view();
    let gr = |raw: &DMatrix<f64>| -> Option<Isometry3<f64>> {
        let (local, global) = gr_features(expert, raw)?;
        inliers.as_ref()?.estimate(raw, &local, &global).ok()
    };
    // The refined pose, Σ_GP of the regressed one and Σ_ICP.
    let rt_icp = |source: &PreparedCloud, raw: &DMatrix<f64>| {
        let p = expert.predict(raw).ok()?;
        let gp = expert.covariance(&p, UncertaintyKind::Gp);
        let (pose, geometric) = refine_with_icp(
            source,
            setup.partition,
            &expert.input,
            &p.partition_from_sensor,
        )
        .ok()?;
        Some((pose, gp, geometric))
    };
    // Their isotropic Σ, from the calibration views like the classical methods'.
    let mut gr_errors = Vec::new();
    let mut rt_icp_errors = Vec::new();
    for &i in &cal {
        let truth = setup.data.samples[i].partition_from_sensor;
        let Ok(source) = prepare_source(&sample_cloud(setup.data, i, None), &expert.input) else {
            continue;
        };
        let Ok(raw) = correspondences_prepared(&source, setup.partition, &expert.input) else {
            continue;
        };
        if let Some(pose) = gr(&raw) {
            gr_errors.push(pose_error(&pose, &truth));
        }
        if let Some((pose, _, _)) = rt_icp(&source, &raw) {
            rt_icp_errors.push(pose_error(&pose, &truth));
        }
    }
    isotropic.insert(AblationMethod::GR, fit_isotropic(&gr_errors));
    isotropic.insert(AblationMethod::RtIcp, fit_isotropic(&rt_icp_errors));
    on_view();
    // The evidential baseline's head, on the expert's frozen backbone and its training views.
    let training: Vec<(DVector<f64>, Vec<f64>)> = training_views
        .into_iter()
        .filter_map(|v| {
            let feature = expert.hidden_feature(v.raw.as_ref().ok()?).ok()?;
            Some((feature, expert.coding.encode(&v.truth).to_vec()))
        })
        .collect();
    let (features, targets): (Vec<_>, Vec<_>) = training.into_iter().unzip();
    let evidential = EvidentialHead::fit(&features, &targets, &EvidentialParams::default());
    on_view();
    let mut records = Vec::new();
    let test = indices(setup.data, Split::Test, params.test_views);
    for (split, ood) in [("id", None), ("ood", Some((&params.ood, params.seed)))] {
        for &i in &test {
            let cloud = sample_cloud(setup.data, i, ood);
            let truth = setup.data.samples[i].partition_from_sensor;
            let mut push =
                |m: AblationMethod, est: Option<(Isometry3<f64>, Matrix6<f64>)>, time_ms: f64| {
                    let (error, covariance) = match est {
                        Some((pose, sigma)) => {
                            let e = pose_error(&pose, &truth);
                            (
                                Some(std::array::from_fn(|k| e[k])),
                                Some((0..36).map(|k| sigma[(k / 6, k % 6)]).collect()),
                            )
                        }
                        None => (None, None),
                    };
                    records.push(AblationRecord {
                        method: m.label(),
                        split,
                        mode,
                        sample: i,
                        error,
                        covariance,
                        time_ms,
                    });
                };
            for m in AblationMethod::ALL {
                let Some((method, partitioned)) = m.classical() else {
                    continue;
                };
                if !params.runs(m) {
                    continue;
                }
                let t = Instant::now();
                let est = classical_estimate(setup, pipeline, &cloud, method, partitioned);
                let time_ms = ms(t);
                let est = est.and_then(|(pose, geometric)| {
                    let sigma = if m == AblationMethod::RpIcpGeometric {
                        geometric
                    } else {
                        isotropic.get(&m).copied().flatten()
                    }?;
                    Some((pose, *sigma.matrix()))
                });
                push(m, est, time_ms);
            }
            // The learned methods share one correspondence step; each is timed as it would run
            // online (correspondences + network [+ GP]).
            let t = Instant::now();
            let source = prepare_source(&cloud, &expert.input).ok();
            let raw = source
                .as_ref()
                .and_then(|s| correspondences_prepared(s, setup.partition, &expert.input).ok());
            let corr_ms = ms(t);
            if params.runs(AblationMethod::GR) {
                let t = Instant::now();
                let est = raw.as_ref().and_then(&gr).and_then(|pose| {
                    let sigma = isotropic.get(&AblationMethod::GR).copied().flatten()?;
                    Some((pose, *sigma.matrix()))
                });
                push(AblationMethod::GR, est, corr_ms + ms(t));
            }
            let t = Instant::now();
            let refined = source
                .as_ref()
                .zip(raw.as_ref())
                .and_then(|(s, r)| rt_icp(s, r));
            let refined_ms = corr_ms + ms(t);
            let est = refined.as_ref().and_then(|(pose, _, _)| {
                let sigma = isotropic.get(&AblationMethod::RtIcp).copied().flatten()?;
                Some((*pose, *sigma.matrix()))
            });
            push(AblationMethod::RtIcp, est, refined_ms);
            push(
                AblationMethod::GpIcp,
                refined.and_then(|(pose, gp, geometric)| {
                    Some((pose, expert.icp?.covariance(&gp, &geometric)))
                }),
                refined_ms,
            );
            let t = Instant::now();
            let regressed = raw.as_ref().and_then(|r| expert.regress(r).ok());
            let rt_ms = corr_ms + ms(t);
            let t = Instant::now();
            let predicted = raw.as_ref().and_then(|r| expert.predict(r).ok());
            let gp_ms = corr_ms + ms(t);
            let t = Instant::now();
            let el = raw.as_ref().and_then(|r| {
                let nig = evidential
                    .as_ref()?
                    .predict(&expert.hidden_feature(r).ok()?)?;
                let gamma: [f64; OUTPUT_DIM] = std::array::from_fn(|o| nig[o].gamma);
                let variances: [f64; OUTPUT_DIM] =
                    std::array::from_fn(|o| nig[o].predictive_variance());
                Some((
                    expert.coding.decode(&gamma),
                    expert.coding.covariance(&gamma, &variances),
                ))
            });
            push(AblationMethod::EL, el, corr_ms + ms(t));
            for m in [
                AblationMethod::RT,
                AblationMethod::CP,
                AblationMethod::GpHomoscedastic,
                AblationMethod::GP,
            ] {
                let kind = match m {
                    AblationMethod::RT => UncertaintyKind::Isotropic,
                    AblationMethod::CP => UncertaintyKind::Conformal,
                    AblationMethod::GpHomoscedastic => UncertaintyKind::GpHomoscedastic,
                    _ => UncertaintyKind::Gp,
                };
                let time_ms = if matches!(m, AblationMethod::RT | AblationMethod::CP) {
                    rt_ms
                } else {
                    gp_ms
                };
                let est = match (m, &regressed, &predicted) {
                    (AblationMethod::RT | AblationMethod::CP, Some(_), Some(p))
                    | (AblationMethod::GP | AblationMethod::GpHomoscedastic, _, Some(p)) => {
                        Some((p.partition_from_sensor, expert.covariance(p, kind)))
                    }
                    _ => None,
                };
                push(m, est, time_ms);
            }
            on_view();
        }
    }
    records
}

/// One row of the ablation table.
#[derive(Debug, Clone, serde::Serialize)]
pub struct AblationSummary {
    /// Method label.
    pub method: &'static str,
    /// Mean ‖δω‖² on ID views that produced an estimate (rad²).
    pub id_rotation_mse: f64,
    /// Mean ‖δt‖² on ID views (m²).
    pub id_translation_mse: f64,
    /// Mean Gaussian NLL on ID views.
    pub id_nll: f64,
    /// Median Gaussian NLL on ID views (the mean is dominated by a few views).
    pub id_nll_median: f64,
    /// Mean ‖δω‖² on OOD views (rad²).
    pub ood_rotation_mse: f64,
    /// Mean ‖δt‖² on OOD views (m²).
    pub ood_translation_mse: f64,
    /// Mean Gaussian NLL on OOD views.
    pub ood_nll: f64,
    /// Median Gaussian NLL on OOD views.
    pub ood_nll_median: f64,
    /// Failure detection: AUROC of tr Σ, OOD (failed estimates count as infinite) vs ID.
    pub auroc: f64,
    /// Fraction of ID errors inside the 1σ region (calibrated: 0.683).
    pub id_coverage_1sigma: f64,
    /// Fraction of ID errors inside the 2σ region (calibrated: 0.954).
    pub id_coverage_2sigma: f64,
    /// Frames per second (1000 / mean time per view, ID and OOD).
    pub fps: f64,
    /// Views without an estimate (ID + OOD).
    pub failures: usize,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// The table from the records (what a reader of the dump can recompute): one row per method
/// that has records, in table order.
pub fn summarize(records: &[AblationRecord]) -> Vec<AblationSummary> {
    AblationMethod::ALL
        .iter()
        .filter(|m| records.iter().any(|r| r.method == m.label()))
        .map(|m| {
            let of = |split: &'static str| {
                records
                    .iter()
                    .filter(move |r| r.method == m.label() && r.split == split)
            };
            let err = |r: &AblationRecord| r.error.map(|e| Vector6::from_column_slice(&e));
            let sigma = |r: &AblationRecord| {
                r.covariance
                    .as_ref()
                    .and_then(|c| Covariance6::new(Matrix6::from_row_slice(c)).ok())
            };
            let rot = |split| {
                mean(
                    of(split)
                        .filter_map(err)
                        .map(|e| e.fixed_rows::<3>(3).norm_squared()),
                )
            };
            let trans = |split| {
                mean(
                    of(split)
                        .filter_map(err)
                        .map(|e| e.fixed_rows::<3>(0).norm_squared()),
                )
            };
            let nlls = |split| -> Vec<f64> {
                of(split)
                    .filter_map(|r| Some(sigma(r)?.negative_log_likelihood(&err(r)?)))
                    .collect()
            };
            let nll = |split| mean(nlls(split).into_iter());
            let score = |r: &AblationRecord| sigma(r).map_or(f64::INFINITY, |s| s.trace());
            let id_scores: Vec<f64> = of("id").map(score).collect();
            let ood_scores: Vec<f64> = of("ood").map(score).collect();
            let maha: Vec<f64> = of("id")
                .filter_map(|r| Some(sigma(r)?.mahalanobis_sq(&err(r)?)))
                .collect();
            AblationSummary {
                method: m.label(),
                id_rotation_mse: rot("id"),
                id_translation_mse: trans("id"),
                id_nll: nll("id"),
                id_nll_median: median(nlls("id")),
                ood_rotation_mse: rot("ood"),
                ood_translation_mse: trans("ood"),
                ood_nll: nll("ood"),
                ood_nll_median: median(nlls("ood")),
                auroc: auroc(&ood_scores, &id_scores).unwrap_or(f64::NAN),
                id_coverage_1sigma: coverage(&maha, 1.0).unwrap_or(f64::NAN),
                id_coverage_2sigma: coverage(&maha, 2.0).unwrap_or(f64::NAN),
                fps: 1000.0
                    / mean(
                        records
                            .iter()
                            .filter(|r| r.method == m.label())
                            .map(|r| r.time_ms),
                    ),
                failures: records
                    .iter()
                    .filter(|r| r.method == m.label() && r.error.is_none())
                    .count(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::AblationMethod;

    #[test]
    fn an_uncertainty_only_run_keeps_exactly_the_methods_on_the_regressors_estimate() {
        let kept: Vec<&str> = AblationMethod::ALL
            .into_iter()
            .filter(|m| m.shares_the_regressor())
            .map(AblationMethod::label)
            .collect();
        assert_eq!(
            kept,
            ["RT", "RT+ICP", "EL", "CP", "GP-homo", "GP", "GP+ICP"]
        );
    }
}

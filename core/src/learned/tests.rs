use nalgebra::{DMatrix, DVector, Isometry3, Matrix6, Translation3, UnitQuaternion, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::coding::OutputCoding;
use super::network::{Dense, INPUT_DIM, OUTPUT_DIM, Regressor, layer_shapes};
use super::ntk::{
    BayesianLayers, LayerWeights, TangentSummary, ntk_kernel, perturb_parameter, tangent_features,
};
use super::train::{Examples, TrainParams, candle_forward, train};
use crate::lie::pose_error;

fn random_net(seed: u64) -> Regressor {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut layers = layer_shapes()
        .map(|(_, rows, cols)| {
            let s = 1.5 / (cols as f64).sqrt();
            Dense {
                w: DMatrix::from_fn(rows, cols, |_, _| rng.random_range(-s..s)),
                b: DVector::from_fn(rows, |_, _| rng.random_range(-0.3..0.3)),
            }
        })
        .into_iter();
    let mut next = || layers.next().expect("six layers");
    Regressor::new([next(), next(), next()], [next(), next(), next()]).expect("shapes")
}

fn random_input(rows: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    DMatrix::from_fn(rows, INPUT_DIM, |_, _| StandardNormal.sample(&mut rng))
}

#[test]
fn tangent_features_match_finite_differences() {
    let net = random_net(1);
    let x = random_input(20, 2);
    let act = net.forward(&x).expect("forward");
    for layers in [
        BayesianLayers::Last,
        BayesianLayers::LastTwo,
        BayesianLayers::Head,
    ] {
        let phi = tangent_features(&net, &act, layers, LayerWeights::UNIT);
        let p = layers.parameter_count(&net);
        assert!(phi.iter().all(|f| f.len() == p));
        // Every parameter of the smaller sets, a stride of the whole head's 47k.
        let stride = if layers == BayesianLayers::Head {
            37
        } else {
            1
        };
        let h = 1e-6;
        for k in (0..p).step_by(stride) {
            let mut plus = net.clone();
            let mut minus = net.clone();
            assert!(perturb_parameter(&mut plus, layers, k, h));
            assert!(perturb_parameter(&mut minus, layers, k, -h));
            let yp = plus.head_forward(act.global.clone()).output;
            let ym = minus.head_forward(act.global.clone()).output;
            for o in 0..OUTPUT_DIM {
                let fd = (yp[o] - ym[o]) / (2.0 * h);
                assert!(
                    (fd - phi[o][k]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "{layers:?} param {k} output {o}: {fd} vs {}",
                    phi[o][k]
                );
            }
        }
        assert!(
            !perturb_parameter(&mut net.clone(), layers, p, 1.0),
            "index P is out of range"
        );
    }
}

#[test]
fn closed_form_ntk_equals_the_tangent_feature_dot_product() {
    let net = random_net(3);
    let a = net.forward(&random_input(15, 4)).expect("a");
    let b = net.forward(&random_input(30, 5)).expect("b");
    for weights in [LayerWeights::UNIT, LayerWeights { h1: 7.0, h2: 0.03 }] {
        for layers in [
            BayesianLayers::Last,
            BayesianLayers::LastTwo,
            BayesianLayers::Head,
        ] {
            let (pa, pb) = (
                tangent_features(&net, &a, layers, weights),
                tangent_features(&net, &b, layers, weights),
            );
            let (sa, sb) = (
                TangentSummary::new(&net, &a, layers, weights),
                TangentSummary::new(&net, &b, layers, weights),
            );
            for o in 0..OUTPUT_DIM {
                let dot: f64 = pa[o].iter().zip(&pb[o]).map(|(x, y)| x * y).sum();
                let k = ntk_kernel(&sa, &sb, o);
                assert!(
                    (dot - k).abs() < 1e-10 * dot.abs().max(1.0),
                    "{layers:?} {weights:?} o={o}: {dot} vs {k}"
                );
            }
        }
    }
}

/// The layer weights are the prior variances of the layers' parameters: φ = diag(√λ) Jᵀ, each
/// layer's block of the unit-weight Jacobian scaled by the square root of its own λ.
#[test]
fn layer_weights_scale_each_layer_s_block_of_the_jacobian() {
    let net = random_net(8);
    let act = net.forward(&random_input(12, 9)).expect("forward");
    let weights = LayerWeights { h1: 4.0, h2: 0.09 };
    let unit = tangent_features(&net, &act, BayesianLayers::Head, LayerWeights::UNIT);
    let scaled = tangent_features(&net, &act, BayesianLayers::Head, weights);
    let h1 = net.head[0].parameter_count();
    let h2 = net.head[1].parameter_count();
    for o in 0..OUTPUT_DIM {
        for (k, (u, s)) in unit[o].iter().zip(&scaled[o]).enumerate() {
            let factor = if k < h1 {
                2.0
            } else if k < h1 + h2 {
                0.3
            } else {
                1.0
            };
            assert!((s - factor * u).abs() <= 1e-15 * u.abs(), "o={o} k={k}");
        }
    }
    assert!(LayerWeights::UNIT.is_valid());
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(!LayerWeights { h1: bad, h2: 1.0 }.is_valid(), "{bad}");
        assert!(!LayerWeights { h1: 1.0, h2: bad }.is_valid(), "{bad}");
    }
}

#[test]
fn the_layer_weight_search_tries_unit_weights_first_and_only_the_bayesian_layers() {
    use super::expert::{LAYER_WEIGHT_GRID, layer_weight_candidates};
    let head = layer_weight_candidates(BayesianLayers::Head);
    assert_eq!(head[0], LayerWeights::UNIT);
    assert_eq!(head.len(), LAYER_WEIGHT_GRID.len().pow(2));
    for (i, a) in head.iter().enumerate() {
        assert!(head[i + 1..].iter().all(|b| b != a), "{a:?} twice");
    }
    let two = layer_weight_candidates(BayesianLayers::LastTwo);
    assert_eq!(two.len(), LAYER_WEIGHT_GRID.len());
    assert!(two.iter().all(|w| w.h1.to_bits() == 1.0f64.to_bits()));
    assert_eq!(
        layer_weight_candidates(BayesianLayers::Last),
        vec![LayerWeights::UNIT]
    );
}

#[test]
fn candle_and_the_f64_network_agree() {
    let net = random_net(6);
    let x = random_input(64, 7);
    let ours = net.forward(&x).expect("forward").output;
    let theirs = candle_forward(&net, &x).expect("candle");
    for o in 0..OUTPUT_DIM {
        assert!(
            (ours[o] - theirs[o]).abs() < 1e-4 * (1.0 + ours[o].abs()),
            "output {o}: {} vs {}",
            ours[o],
            theirs[o]
        );
    }
    assert!(
        net.forward(&DMatrix::zeros(0, INPUT_DIM)).is_none(),
        "no correspondences, no output"
    );
}

fn toy_examples(n: usize, seed: u64) -> Examples {
    // Targets a smooth function of the pooled inputs: learnable by the network.
    let mut inputs = Vec::new();
    let mut targets = Vec::new();
    for i in 0..n {
        let x = random_input(16, seed + i as u64);
        let m: Vec<f64> = (0..INPUT_DIM).map(|j| x.column(j).mean()).collect();
        targets.push(std::array::from_fn(|o| 2.0 * m[o] - m[(o + 1) % INPUT_DIM]));
        inputs.push(x);
    }
    Examples { inputs, targets }
}

#[test]
fn training_is_deterministic_for_a_seed_and_learns() {
    let data = toy_examples(64, 100);
    let val = toy_examples(16, 900);
    let params = TrainParams {
        epochs: 30,
        batch_size: 16,
        seed: 3,
        ..TrainParams::default()
    };
    let mut losses = Vec::new();
    let a = train(&data, &val, &params, &mut |r| losses.push(r.train_loss)).expect("train");
    let b = train(&data, &val, &params, &mut |_| {}).expect("train again");
    assert_eq!(a, b, "same seed, same weights");
    let c =
        train(&data, &val, &TrainParams { seed: 4, ..params }, &mut |_| {}).expect("other seed");
    assert_ne!(a, c);
    let (first, last) = (losses[0], losses[losses.len() - 1]);
    assert!(last < 0.6 * first, "loss {first} → {last}");
    let bad = Examples {
        inputs: vec![random_input(4, 1)],
        targets: vec![],
    };
    assert!(train(&bad, &val, &params, &mut |_| {}).is_err());
    assert!(train(&Examples::default(), &val, &params, &mut |_| {}).is_err());
}

fn pose(rx: f64, ry: f64, rz: f64, t: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_euler_angles(rx, ry, rz),
    )
}

#[test]
fn output_coding_round_trips_and_maps_variances_like_monte_carlo() {
    let poses: Vec<Isometry3<f64>> = (0..50)
        .map(|i| {
            let s = f64::from(i) / 50.0;
            pose(
                0.3 + 0.2 * s,
                -0.1 * s,
                1.0 + 0.4 * s,
                [1.0 + s, -0.5 * s, 0.8],
            )
        })
        .collect();
    let coding = OutputCoding::fit(&poses).expect("fit");
    for p in &poses {
        let back = coding.decode(&coding.encode(p));
        assert!(pose_error(&back, p).norm() < 1e-10);
    }
    let y = coding.encode(&poses[40]);
    let var = [0.02, 0.05, 0.01, 0.03, 0.02, 0.04];
    let sigma = coding.covariance(&y, &var);
    // Monte Carlo: perturb the outputs, decode, measure the DESIGN §2 error's covariance.
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mean_pose = coding.decode(&y);
    let n = 40_000;
    let mut acc = Matrix6::zeros();
    for _ in 0..n {
        let g: [f64; 6] = std::array::from_fn(|o| {
            y[o] + var[o].sqrt() * {
                let z: f64 = StandardNormal.sample(&mut rng);
                z
            }
        });
        let d: Vector6<f64> = pose_error(&mean_pose, &coding.decode(&g));
        acc += d * d.transpose();
    }
    let mc = acc / f64::from(n);
    for i in 0..6 {
        for j in 0..6 {
            let scale = (sigma[(i, i)] * sigma[(j, j)]).sqrt();
            assert!(
                (mc[(i, j)] - sigma[(i, j)]).abs() < 0.05 * scale,
                "({i},{j}): MC {} vs {}",
                mc[(i, j)],
                sigma[(i, j)]
            );
        }
    }
}

mod expert_on_the_twin {
    use std::collections::HashMap;
    use std::sync::OnceLock;

    use safetensors::SafeTensors;
    use safetensors::tensor::TensorView;

    use super::super::expert::{Expert, GpConfig, InducingSelection, UncertaintyKind};
    use super::super::fit::fit_expert;
    use super::super::input::{InputParams, correspondences, prepare_target};
    use super::super::model_file::{self, ModelFileError};
    use super::super::train::TrainParams;
    use super::super::views::sample_cloud;
    use super::super::{BayesianLayers, LayerWeights, LearnedError};
    use crate::cloud::{PointCloud, SpatialIndex};
    use crate::dataset::{DatasetParams, ModeDataset, Split, build_mode};
    use crate::eval::registration::TWIN_DENSITY_PER_M2;
    use crate::registration::pipeline::PreparedCloud;
    use crate::task_mode::TaskMode;
    use crate::twin::DigitalTwin;
    use crate::uncertainty::PosteriorForm;

    struct Fixture {
        data: ModeDataset,
        target: PreparedCloud,
        expert: Expert,
    }

    fn fixture() -> &'static Fixture {
        static F: OnceLock<Fixture> = OnceLock::new();
        F.get_or_init(|| {
            let twin = DigitalTwin::mockup().expect("twin");
            let bvh = twin.bvh().expect("bvh");
            let index = SpatialIndex::build(twin.sample_cloud(TWIN_DENSITY_PER_M2, 1).points());
            let mut params = DatasetParams::default();
            params.views.count = 60;
            params.views.seed = 2;
            params.validation_every = 4;
            let data =
                build_mode(&twin, &bvh, &index, TaskMode::GraspValve, &params).expect("data");
            let input = InputParams {
                correspondences: 64,
                ..InputParams::default()
            };
            let target = prepare_target(
                &twin.partition_cloud(TaskMode::GraspValve, &bvh).expect("q"),
                &input,
            )
            .expect("target");
            let train = TrainParams {
                epochs: 8,
                ..TrainParams::default()
            };
            let gp = GpConfig {
                layers: BayesianLayers::Head,
                ..GpConfig::default()
            };
            let expert = fit_expert(
                &data,
                &target,
                input,
                &train,
                gp,
                "test".into(),
                &mut |_| {},
            )
            .expect("fit");
            Fixture {
                data,
                target,
                expert,
            }
        })
    }

    fn test_input(f: &Fixture) -> nalgebra::DMatrix<f64> {
        let i = (0..f.data.samples.len())
            .find(|&i| f.data.samples[i].split == Split::Test)
            .expect("a test view");
        correspondences(&sample_cloud(&f.data, i, None), &f.target, &f.expert.input).expect("input")
    }

    #[test]
    fn an_expert_gives_a_positive_definite_covariance_for_every_method() {
        let f = fixture();
        assert_eq!(
            f.expert.posterior_form(),
            PosteriorForm::FunctionSpace,
            "N < P for the whole head"
        );
        let p = f.expert.predict(&test_input(f)).expect("predict");
        for kind in [
            UncertaintyKind::Gp,
            UncertaintyKind::GpHomoscedastic,
            UncertaintyKind::Conformal,
            UncertaintyKind::Isotropic,
        ] {
            let sigma = f.expert.covariance(&p, kind);
            crate::lie::Covariance6::new(sigma).unwrap_or_else(|e| panic!("{kind:?}: {e}"));
        }
    }

    #[test]
    fn calibrating_on_a_dataset_fits_the_log_linear_noise_and_rescales_kappa() {
        let f = fixture();
        let mut expert = f.expert.clone();
        let params = crate::uncertainty::LogLinearParams::default();
        let used =
            super::super::fit::calibrate_on_dataset(&mut expert, &f.data, &f.target, &params)
                .expect("calibrate");
        assert!(used > 40, "{used} of 60 views used");
        let noise = expert.calibration.noise.as_ref().expect("log-linear noise");
        assert_eq!(noise.len(), 6);
        assert!(
            noise
                .iter()
                .all(|n| n.epistemic_scale > 0.0 && n.weights.len() == 18)
        );
        assert_eq!(
            (expert.beta, expert.icp),
            (None, None),
            "β belonged to the old Σ"
        );
        // κ is the ML scale of the new Σ on the calibration views: there, mean δᵀΣ⁻¹δ = 6.
        let views = super::super::views::view_inputs(
            &f.data,
            &f.target,
            &expert.input,
            &[Split::Train, Split::Validation, Split::Test],
            None,
        );
        let distances: Vec<f64> = views
            .iter()
            .filter_map(|v| {
                let p = expert.predict(v.raw.as_ref().ok()?).ok()?;
                let sigma =
                    crate::lie::Covariance6::new(expert.covariance(&p, UncertaintyKind::Gp))
                        .expect("positive definite");
                let e = crate::lie::pose_error(&p.partition_from_sensor, &v.truth);
                Some(sigma.mahalanobis_sq(&e))
            })
            .collect();
        let mean = distances.iter().sum::<f64>() / distances.len() as f64;
        assert!((mean - 6.0).abs() < 1e-6, "mean δᵀΣ⁻¹δ = {mean}");
        // A second calibration on the same views gives the same κ (it is not compounded).
        let kappa = expert.calibration.gp_scale;
        super::super::fit::calibrate_on_dataset(&mut expert, &f.data, &f.target, &params)
            .expect("again");
        assert!((expert.calibration.gp_scale - kappa).abs() < 1e-9 * kappa);
        // The model file keeps the noise: the same Σ after a round trip.
        let p = expert.predict(&test_input(f)).expect("predict");
        let back =
            model_file::decode(&model_file::encode(&expert).expect("encode")).expect("decode");
        assert_eq!(
            back.covariance(&p, UncertaintyKind::Gp),
            expert.covariance(&p, UncertaintyKind::Gp)
        );
        // A file whose noise does not match the network's features is refused, by name.
        let cut = rewrite(&model_file::encode(&expert).expect("encode"), |j| {
            if let Some(w) = j["calibration"]["noise"][0]["weights"].as_array_mut() {
                w.pop();
            }
        });
        let e = model_file::decode(&cut).expect_err("a noise model over 17 features");
        assert!(e.to_string().contains("calibration.noise"), "{e}");
        // Features the noise cannot read make Σ non-finite, which the authority refuses.
        let mut broken = p.clone();
        broken.hidden[0] = f64::NAN;
        let sigma = expert.covariance(&broken, UncertaintyKind::Gp);
        assert!(sigma.iter().any(|v| !v.is_finite()));
    }

    #[test]
    fn greedy_inducing_views_stay_closer_to_the_exact_gp_than_a_stride() {
        let f = fixture();
        let config = f.expert.config();
        let n = f.expert.gp_train_global().len();
        let variant = |inducing: Option<usize>, inducing_selection: InducingSelection| {
            let mut h = config.clone();
            h.gp = GpConfig {
                inducing,
                inducing_selection,
                ..h.gp
            };
            Expert::from_config(h, f.expert.net.clone(), f.expert.gp_train_global().to_vec())
                .expect("expert")
        };
        let exact = variant(None, InducingSelection::Greedy);
        let inputs: Vec<_> = (0..f.data.samples.len())
            .filter(|&i| f.data.samples[i].split == Split::Test)
            .map(|i| {
                correspondences(&sample_cloud(&f.data, i, None), &f.target, &f.expert.input)
                    .expect("input")
            })
            .collect();
        let epistemic = |e: &Expert| -> Vec<[f64; 6]> {
            inputs
                .iter()
                .map(|x| e.predict(x).expect("predict").epistemic)
                .collect()
        };
        let truth = epistemic(&exact);
        // Mean |log(var_sparse / var_exact)| over test views and outputs.
        let error = |e: &Expert| -> f64 {
            let v = epistemic(e);
            let logs: Vec<f64> = v
                .iter()
                .zip(&truth)
                .flat_map(|(a, b)| (0..6).map(move |o| (a[o].max(1e-300) / b[o]).ln().abs()))
                .collect();
            logs.iter().sum::<f64>() / logs.len() as f64
        };
        let m = n / 4;
        let greedy = error(&variant(Some(m), InducingSelection::Greedy));
        let stride = error(&variant(Some(m), InducingSelection::Stride));
        assert!(
            greedy < stride,
            "M = {m} of {n}: greedy {greedy:.4} against stride {stride:.4}"
        );
        // All but one view: greedy leaves out the one the others explain best.
        let almost = error(&variant(Some(n - 1), InducingSelection::Greedy));
        assert!(almost < 0.05 * stride, "M = N − 1: {almost:.5}");
    }

    #[test]
    fn weight_and_function_space_experts_agree() {
        let f = fixture();
        let config = f.expert.config();
        // The last two layers with unequal prior variances: P = 2166 > N, both forms forced.
        for (layers, weights) in [
            (BayesianLayers::Last, LayerWeights::UNIT),
            (BayesianLayers::LastTwo, LayerWeights { h1: 1.0, h2: 0.2 }),
        ] {
            let mut variances = Vec::new();
            for form in [PosteriorForm::WeightSpace, PosteriorForm::FunctionSpace] {
                let mut h = config.clone();
                h.gp = GpConfig {
                    layers,
                    form,
                    ..h.gp
                };
                h.calibration.layer_weights = weights;
                let e = Expert::from_config(
                    h,
                    f.expert.net.clone(),
                    f.expert.gp_train_global().to_vec(),
                )
                .expect("expert");
                assert_eq!(e.posterior_form(), form);
                variances.push(e.predict(&test_input(f)).expect("predict").epistemic);
            }
            for (o, (&a, &b)) in variances[0].iter().zip(&variances[1]).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-8 * a.abs(),
                    "{layers:?} output {o}: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn icp_refinement_tightens_the_regressed_pose_and_adds_a_psd_term() {
        let f = fixture();
        let (mut regressed, mut refined) = (0.0, 0.0);
        for i in (0..f.data.samples.len()).filter(|&i| f.data.samples[i].split == Split::Test) {
            let truth = f.data.samples[i].partition_from_sensor;
            let source = super::super::input::prepare_source(
                &sample_cloud(&f.data, i, None),
                &f.expert.input,
            )
            .expect("source");
            let raw =
                super::super::input::correspondences_prepared(&source, &f.target, &f.expert.input)
                    .expect("input");
            let p = f.expert.predict(&raw).expect("predict");
            let (pose, geometric) = super::super::refinement::refine_with_icp(
                &source,
                &f.target,
                &f.expert.input,
                &p.partition_from_sensor,
            )
            .expect("ICP from the regressed pose");
            regressed += crate::lie::pose_error(&p.partition_from_sensor, &truth).norm_squared();
            refined += crate::lie::pose_error(&pose, &truth).norm_squared();
            // Σ_GP + Σ_ICP ⪰ Σ_GP: the added term is a covariance (symmetric, PSD).
            let eig = nalgebra::SymmetricEigen::new(geometric).eigenvalues;
            assert!(eig.min() >= -1e-12 * eig.max().abs(), "{eig}");
            assert!((geometric - geometric.transpose()).norm() <= 1e-12 * geometric.norm());
        }
        assert!(
            refined < 0.5 * regressed,
            "ICP from the regressed pose: Σ‖δ‖² {refined} vs {regressed} before"
        );
    }

    #[test]
    fn the_encoder_features_are_the_pooled_global_feature_s_rows() {
        let f = fixture();
        let raw = test_input(f);
        let features = f.expert.encoder_features(&raw).expect("features");
        let (x, local, global) = (&features.normalised, &features.local, &features.global);
        assert_eq!(
            (x.nrows(), local.nrows(), local.ncols()),
            (raw.nrows(), raw.nrows(), 80)
        );
        // The last layer's max and mean over the rows are the global feature's last 160 values.
        let offset = global.len() - 160;
        for c in 0..80 {
            let column = local.column(c);
            assert_eq!(column.max().to_bits(), global[offset + c].to_bits());
            let mean = column.sum() / column.len() as f64;
            assert!((mean - global[offset + 80 + c]).abs() <= 1e-12 * (1.0 + mean.abs()));
        }
    }

    #[test]
    fn bad_clouds_are_errors_not_estimates() {
        let f = fixture();
        let empty = PointCloud::new("sensor", vec![]);
        assert!(matches!(
            correspondences(&empty, &f.target, &f.expert.input),
            Err(LearnedError::Registration(_))
        ));
        let nan = PointCloud::new(
            "sensor",
            vec![nalgebra::Point3::new(f64::NAN, 0.0, 1.0); 500],
        );
        assert!(correspondences(&nan, &f.target, &f.expert.input).is_err());
        let raw = nalgebra::DMatrix::from_element(3, 7, f64::NAN);
        assert!(
            f.expert.predict(&raw).is_err(),
            "NaN features must not give a finite-looking Σ"
        );
        assert!(f.expert.predict(&nalgebra::DMatrix::zeros(0, 7)).is_err());
    }

    #[test]
    fn icp_refinement_needs_every_expert_calibrated_for_it() {
        use super::super::Mixture;
        use super::super::mixture::MixtureError;
        use super::super::refinement::IcpCombination;
        let f = fixture();
        let twin = DigitalTwin::mockup().expect("twin");
        let bvh = twin.bvh().expect("bvh");
        let experts = |icp: Option<IcpCombination>| {
            TaskMode::ALL
                .iter()
                .map(|&mode| {
                    let mut e = f.expert.clone();
                    e.mode = mode;
                    e.beta = Some(0.05);
                    e.icp = icp;
                    e
                })
                .collect::<Vec<_>>()
        };
        let plain = Mixture::new(experts(None), &twin, &bvh).expect("mixture");
        let betas =
            |m: &Mixture| TaskMode::ALL.map(|mode| m.expert(mode).0.beta_for(m.icp_refinement()));
        assert_eq!(betas(&plain), [Some(0.05); 4]);
        assert!(matches!(
            plain.with_icp_refinement(true),
            Err(MixtureError::NoIcpCalibration(TaskMode::GraspValve))
        ));
        let combination = IcpCombination {
            gp_scale: 0.01,
            icp_scale: 100.0,
            beta: 0.002,
        };
        let refined = Mixture::new(experts(Some(combination)), &twin, &bvh)
            .expect("mixture")
            .with_icp_refinement(true)
            .expect("calibrated for it");
        assert_eq!(
            betas(&refined),
            [Some(0.002); 4],
            "the refined estimate's β"
        );
        let i = (0..f.data.samples.len())
            .find(|&i| f.data.samples[i].split == Split::Test)
            .expect("a test view");
        let (pose, sigma) = refined
            .estimate(TaskMode::GraspValve, &sample_cloud(&f.data, i, None))
            .expect("refined estimate");
        let truth = f.data.samples[i].partition_from_sensor;
        assert!(crate::lie::pose_error(&pose, &truth).norm() < 0.1);
        assert!(sigma.trace() > 0.0);
    }

    fn rewrite(bytes: &[u8], edit: impl Fn(&mut serde_json::Value)) -> Vec<u8> {
        let st = SafeTensors::deserialize(bytes).expect("st");
        let (_, meta) = SafeTensors::read_metadata(bytes).expect("meta");
        let mut json: serde_json::Value =
            serde_json::from_str(&meta.metadata().as_ref().expect("m")["spirit"]).expect("json");
        edit(&mut json);
        let tensors: Vec<(String, TensorView<'_>)> = st.tensors();
        safetensors::serialize(
            tensors,
            Some(HashMap::from([("spirit".to_string(), json.to_string())])),
        )
        .expect("ser")
    }

    #[test]
    fn the_model_file_round_trips_and_names_what_is_wrong() {
        let f = fixture();
        let bytes = model_file::encode(&f.expert).expect("encode");
        let back = model_file::decode(&bytes).expect("decode");
        let x = test_input(f);
        let (a, b) = (
            f.expert.predict(&x).expect("a"),
            back.predict(&x).expect("b"),
        );
        assert!(
            a.output
                .iter()
                .zip(&b.output)
                .all(|(x, y)| x.to_bits() == y.to_bits()),
            "f32 weights are stored exactly"
        );
        for o in 0..6 {
            assert!(
                (a.epistemic[o] - b.epistemic[o]).abs() <= 1e-12 * a.epistemic[o].abs().max(1e-300)
            );
        }
        let cut = model_file::decode(&bytes[..bytes.len() / 2]).expect_err("cut");
        assert!(matches!(cut, ModelFileError::Safetensors(_)), "{cut}");
        assert!(model_file::decode(b"not a model").is_err());
        // Files written before the ICP refinement existed read as uncalibrated for it; a
        // calibrated one round-trips.
        let mut calibrated = f.expert.clone();
        calibrated.icp = Some(super::super::refinement::IcpCombination {
            gp_scale: 0.1,
            icp_scale: 30.0,
            beta: 0.004,
        });
        let back =
            model_file::decode(&model_file::encode(&calibrated).expect("encode")).expect("decode");
        assert_eq!(back.icp, calibrated.icp);
        let old = rewrite(&model_file::encode(&calibrated).expect("encode"), |j| {
            j.as_object_mut().expect("object").remove("icp");
        });
        assert_eq!(model_file::decode(&old).expect("an older file").icp, None);
        // The chosen layer weights are one of the search's candidates and round-trip; a file
        // written before they were stored reads as unit weights, the kernel it was fitted with.
        let chosen = f.expert.calibration.layer_weights;
        assert!(
            super::super::expert::layer_weight_candidates(BayesianLayers::Head).contains(&chosen),
            "{chosen:?}"
        );
        assert_eq!(back.calibration.layer_weights, chosen);
        let unweighted = rewrite(&bytes, |j| {
            j["calibration"]
                .as_object_mut()
                .expect("calibration")
                .remove("layer_weights");
        });
        assert_eq!(
            model_file::decode(&unweighted)
                .expect("an older file")
                .calibration
                .layer_weights,
            LayerWeights::UNIT
        );
        let negative = rewrite(&bytes, |j| {
            j["calibration"]["layer_weights"]["h1"] = (-1.0).into();
        });
        let e = model_file::decode(&negative).expect_err("negative layer weight");
        assert!(e.to_string().contains("layer weights"), "{e}");
        let v2 = rewrite(&bytes, |j| j["version"] = 2.into());
        let e = model_file::decode(&v2).expect_err("version");
        assert!(e.to_string().contains("version 2"), "{e}");
        let modes = rewrite(&bytes, |j| j["mode_count"] = 3.into());
        let e = model_file::decode(&modes).expect_err("modes");
        assert!(e.to_string().contains("3-mode"), "{e}");
        let other = rewrite(&bytes, |j| j["format"] = "onnx".into());
        assert!(matches!(
            model_file::decode(&other),
            Err(ModelFileError::Format { .. })
        ));
        // A weight tensor with NaN.
        let st = SafeTensors::deserialize(&bytes).expect("st");
        let (_, meta) = SafeTensors::read_metadata(&bytes).expect("meta");
        let mut owned: Vec<(String, safetensors::Dtype, Vec<usize>, Vec<u8>)> = st
            .tensors()
            .into_iter()
            .map(|(n, v)| (n, v.dtype(), v.shape().to_vec(), v.data().to_vec()))
            .collect();
        // A missing tensor.
        let views: Vec<(String, TensorView<'_>)> = owned
            .iter()
            .filter(|t| t.0 != "gp.train_global")
            .map(|(n, d, s, b)| (n.clone(), TensorView::new(*d, s.clone(), b).expect("view")))
            .collect();
        let missing = safetensors::serialize(views, meta.metadata().clone()).expect("ser");
        let e = model_file::decode(&missing).expect_err("missing");
        assert!(e.to_string().contains("gp.train_global"), "{e}");
        let w = owned
            .iter_mut()
            .find(|t| t.0 == "head.2.weight")
            .expect("head");
        w.3[..4].copy_from_slice(&f32::NAN.to_le_bytes());
        let views: Vec<(String, TensorView<'_>)> = owned
            .iter()
            .map(|(n, d, s, b)| (n.clone(), TensorView::new(*d, s.clone(), b).expect("view")))
            .collect();
        let nan = safetensors::serialize(views, meta.metadata().clone()).expect("ser");
        let e = model_file::decode(&nan).expect_err("nan");
        assert!(e.to_string().contains("head.2.weight"), "{e}");
    }
}

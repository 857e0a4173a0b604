//! The `spirit` binary end to end: files in, JSON out, and clear errors for bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn spirit(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_spirit"))
        .args(args)
        .output()
        .expect("spirit runs")
}

fn ok(args: &[&str]) -> String {
    let out = spirit(args);
    assert!(
        out.status.success(),
        "spirit {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

fn fails(args: &[&str]) -> String {
    let out = spirit(args);
    assert!(!out.status.success(), "spirit {args:?} should fail");
    String::from_utf8(out.stderr).expect("utf-8")
}

/// `register --source S --target T --method M` followed by `extra`.
fn register_args<'a>(
    source: &'a str,
    target: &'a str,
    method: &'a str,
    extra: &[&'a str],
) -> Vec<&'a str> {
    let mut v = vec![
        "register", "--source", source, "--target", target, "--method", method,
    ];
    v.extend_from_slice(extra);
    v
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("spirit-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("mkdir");
    d
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn matrix(v: &serde_json::Value) -> nalgebra::Isometry3<f64> {
    let m: Vec<f64> = v
        .as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect();
    spirit_core::lie::isometry_from_matrix(&nalgebra::Matrix4::from_row_slice(&m)).expect("rigid")
}

#[test]
fn sample_then_register_recovers_the_ground_truth() {
    let dir = temp_dir("sample");
    ok(&[
        "twin",
        "sample",
        "--mode",
        "pick-cage",
        "--view",
        "2",
        "--out",
        s(&dir),
    ]);
    let truth: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("ground_truth.json")).expect("written"),
    )
    .expect("json");
    let out = ok(&register_args(
        s(&dir.join("source.ply")),
        s(&dir.join("target.ply")),
        "ransac+icp",
        &["--json"],
    ));
    let r: serde_json::Value = serde_json::from_str(&out).expect("one JSON object");
    let est = matrix(&r["target_from_source"]);
    let gt = matrix(&truth["partition_from_sensor"]);
    assert!(spirit_core::lie::rotation_angle_between(&est, &gt).to_degrees() < 2.0);
    assert!(spirit_core::lie::translation_between(&est, &gt) < 0.05);
    assert_eq!(r["covariance"].as_array().expect("formed").len(), 36);
    // RANSAC's hypotheses alone (no cliques) recover it too on a partition.
    let plain = ok(&register_args(
        s(&dir.join("source.ply")),
        s(&dir.join("target.ply")),
        "ransac+icp",
        &["--json", "--no-cliques"],
    ));
    let plain: serde_json::Value = serde_json::from_str(&plain).expect("one JSON object");
    let plain = matrix(&plain["target_from_source"]);
    assert!(spirit_core::lie::rotation_angle_between(&plain, &gt).to_degrees() < 2.0);
    assert!(spirit_core::lie::translation_between(&plain, &gt) < 0.05);
    for stage in [
        "downsample",
        "normals",
        "features",
        "global",
        "refine",
        "total",
    ] {
        assert!(
            r["timing_ms"][stage].as_f64().expect("timed") >= 0.0,
            "{stage}"
        );
    }
    // ICP from the ground truth stays there.
    let icp = ok(&register_args(
        s(&dir.join("source.ply")),
        s(&dir.join("target.ply")),
        "icp-plane",
        &[
            "--init",
            s(&dir.join("partition_from_sensor.txt")),
            "--json",
        ],
    ));
    let r: serde_json::Value = serde_json::from_str(&icp).expect("json");
    assert!(spirit_core::lie::translation_between(&matrix(&r["target_from_source"]), &gt) < 0.02);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn twin_export_loads_back_and_views_are_json() {
    let dir = temp_dir("export");
    let listed = ok(&["twin", "export", "--out", s(&dir)]);
    assert!(listed.contains("twin.json") && listed.contains("valve.ply"));
    let views = ok(&[
        "twin",
        "views",
        "--mode",
        "turn-valve",
        "--count",
        "10",
        "--twin",
        s(&dir),
    ]);
    let v: serde_json::Value = serde_json::from_str(&views).expect("json");
    assert_eq!(v["modes"][0]["views"].as_array().expect("views").len(), 10);
    let bad = dir.join("twin.json");
    std::fs::write(&bad, "{ not json").expect("write");
    let err = fails(&["twin", "views", "--twin", s(&dir)]);
    assert!(err.contains("twin.json"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_inputs_get_errors_that_name_them() {
    let dir = temp_dir("bad");
    ok(&["twin", "sample", "--mode", "grasp-valve", "--out", s(&dir)]);
    let src = dir.join("source.ply");
    let tgt = dir.join("target.ply");
    // An empty cloud.
    let empty = dir.join("empty.ply");
    std::fs::write(&empty, "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n")
        .expect("write");
    let err = fails(&register_args(s(&empty), s(&tgt), "ransac", &[]));
    assert!(
        err.contains("empty.ply") && err.contains("source cloud has 0 points"),
        "{err}"
    );
    // A truncated file.
    let cut = dir.join("cut.ply");
    let bytes = std::fs::read(&tgt).expect("read");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).expect("write");
    let err = fails(&register_args(s(&src), s(&cut), "ransac", &[]));
    assert!(
        err.contains("cut.ply") && err.contains("truncated"),
        "{err}"
    );
    // A non-rigid --init.
    let init = dir.join("scale.txt");
    std::fs::write(&init, "2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n").expect("write");
    let err = fails(&register_args(
        s(&src),
        s(&tgt),
        "icp-plane",
        &["--init", s(&init)],
    ));
    assert!(
        err.contains("scale.txt") && err.contains("not a rigid transform"),
        "{err}"
    );
    std::fs::write(&init, "1 0 0\n").expect("write");
    let err = fails(&register_args(
        s(&src),
        s(&tgt),
        "icp-plane",
        &["--init", s(&init)],
    ));
    assert!(err.contains("expected 16 numbers"), "{err}");
    let err = fails(&register_args(
        s(&src),
        s(&tgt),
        "ransac",
        &["--init", s(&init)],
    ));
    assert!(err.contains("only used by icp"), "{err}");
    // Fewer points than a method needs.
    let few = dir.join("few.ply");
    std::fs::write(&few, "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n")
        .expect("write");
    let err = fails(&register_args(s(&few), s(&tgt), "icp-point", &[]));
    assert!(err.contains("source cloud has 3 points"), "{err}");
    // NaN points are dropped and counted, not propagated.
    let nan = dir.join("nan.ply");
    std::fs::write(&nan, "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nend_header\nnan 0 0\n0 inf 0\n")
        .expect("write");
    let err = fails(&register_args(s(&nan), s(&tgt), "icp-point", &[]));
    assert!(err.contains("dropping 2 non-finite"), "{err}");
    let err = fails(&register_args(
        s(&src),
        s(&tgt),
        "ransac",
        &["--voxel", "0"],
    ));
    assert!(err.contains("--voxel"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn eval_registration_reports_every_method() {
    let out = ok(&["eval", "registration", "--scenes", "4", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    let summaries = v["summaries"].as_array().expect("summaries");
    assert_eq!(summaries.len(), 12);
    let labels: Vec<&str> = summaries
        .iter()
        .map(|s| s["label"].as_str().expect("label"))
        .collect();
    for l in ["RG", "FG", "RP", "FP"] {
        assert!(labels.contains(&l), "{labels:?}");
    }
    let rp_icp = summaries
        .iter()
        .find(|s| s["label"] == "ransac+icp (partition)")
        .expect("present");
    assert!(
        rp_icp["success_rate"].as_f64().expect("rate") >= 0.75,
        "{rp_icp}"
    );
    assert_eq!(v["records"].as_array().expect("records").len(), 4 * 12);
}

#[test]
fn recover_repairs_a_truncated_recording_and_refuses_garbage() {
    use prost::Message;
    let dir = temp_dir("recover");
    let mut rec = spirit_core::record::Recorder::new(
        std::io::Cursor::new(Vec::new()),
        spirit_core::record::RecorderOptions::default(),
    )
    .expect("header");
    let ch = rec
        .spirit_channel::<spirit_core::msg::v1::Wrench>("spirit/r1/cmd/wrench")
        .expect("channel");
    for k in 0..50 {
        let w =
            spirit_core::msg::convert::wrench_to_wire(k, "world", &nalgebra::Vector6::repeat(1.0))
                .encode_to_vec();
        rec.write(ch, k, k, &w).expect("write");
    }
    let full = rec.finish().expect("finish").into_inner();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &full[..full.len() - 40]).expect("write");
    let out = ok(&["recover", s(&cut), "--json"]);
    let r: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert_eq!(
        r["messages"], 50,
        "the footer was lost, every message survives"
    );
    assert!(dir.join("cut.recovered.mcap").exists());
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"hello").expect("write");
    let err = fails(&["recover", s(&junk)]);
    assert!(
        err.contains("junk.mcap") && err.contains("not an MCAP"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn settings_files_supply_flags_and_the_command_line_wins() {
    let dir = std::env::temp_dir().join(format!("spirit-settings-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let file = dir.join("views.toml");
    std::fs::write(&file, "mode = \"pick-cage\"\ncount = 7\nseed = 3\n").expect("write");
    let path = file.display().to_string();
    let from_file = ok(&["twin", "views", "--settings", &path]);
    let typed = ok(&[
        "twin",
        "views",
        "--mode",
        "pick-cage",
        "--count",
        "7",
        "--seed",
        "3",
    ]);
    assert_eq!(from_file, typed);
    let overridden = ok(&["twin", "views", "--settings", &path, "--count", "4"]);
    let typed4 = ok(&[
        "twin",
        "views",
        "--mode",
        "pick-cage",
        "--count",
        "4",
        "--seed",
        "3",
    ]);
    assert_eq!(overridden, typed4);
    std::fs::write(&file, "[net]\nmode = \"client\"\n").expect("write");
    let err = fails(&["twin", "views", "--settings", &path]);
    assert!(err.contains("`net`"), "{err}");
    std::fs::write(&file, "cuont = 7\n").expect("write");
    let err = fails(&["twin", "views", "--settings", &path]);
    assert!(err.contains("--cuont"), "{err}");
    let err = fails(&["twin", "views", "--settings", "/nonexistent/views.toml"]);
    assert!(err.contains("/nonexistent/views.toml"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn dataset_writes_a_file_per_mode_that_reads_back() {
    let dir = temp_dir("dataset");
    let report = ok(&[
        "dataset",
        "--out",
        s(&dir),
        "--mode",
        "turn-valve",
        "--count",
        "12",
        "--validation-every",
        "3",
    ]);
    let v: serde_json::Value = serde_json::from_str(&report).expect("json");
    assert_eq!(v["format_version"], 1);
    let bytes = std::fs::read(dir.join("turn_valve.spds")).expect("the mode's file");
    let data = spirit_core::dataset::format::decode(&bytes).expect("it reads back");
    assert_eq!(data.samples.len(), 12);
    assert_eq!(data.header.counts.iter().sum::<usize>(), 12);
    assert!(data.header.counts[1] > 0, "a validation slice");
    let e = fails(&["dataset", "--out", s(&dir), "--voxel", "0"]);
    assert!(e.contains("--voxel"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn train_calibrate_and_ablate_a_small_dataset_end_to_end() {
    let dir = temp_dir("learned");
    let data = dir.join("data");
    let models = dir.join("models");
    let dump = dir.join("dump.jsonl");
    let plot = dir.join("ablation.png");
    for mode in ["grasp-valve", "turn-valve", "pick-cage", "place-cage"] {
        ok(&[
            "dataset",
            "--out",
            s(&data),
            "--mode",
            mode,
            "--count",
            "40",
            "--validation-every",
            "2",
        ]);
    }
    let out = ok(&[
        "train",
        "--data",
        s(&data),
        "--out",
        s(&models),
        "--all",
        "--epochs",
        "3",
        "--correspondences",
        "48",
    ]);
    let summary: serde_json::Value = serde_json::from_str(&out).expect("train prints JSON");
    assert_eq!(summary["experts"].as_array().map(Vec::len), Some(4));
    ok(&["calibrate", "--models", s(&models), "--data", s(&data)]);
    let cal: serde_json::Value = serde_json::from_slice(
        &std::fs::read(models.join("calibration.json")).expect("calibration.json"),
    )
    .expect("json");
    assert_eq!(cal["modes"].as_array().map(Vec::len), Some(4));
    let bytes = std::fs::read(models.join("grasp_valve.safetensors")).expect("expert");
    let expert = spirit_core::learned::model_file::decode(&bytes).expect("expert reads back");
    assert!(
        expert.beta.is_some_and(|b| b > 0.0),
        "β stored in the expert"
    );
    let icp = expert.icp.expect("the ICP-refined estimate calibrated too");
    assert!(
        icp.beta > 0.0 && icp.gp_scale > 0.0 && icp.icp_scale > 0.0,
        "{icp:?}"
    );
    assert_eq!(
        cal["icp_refined"]["modes"].as_array().map(Vec::len),
        Some(4)
    );
    let out = ok(&[
        "eval",
        "ablation",
        "--data",
        s(&data),
        "--models",
        s(&models),
        "--mode",
        "grasp-valve",
        "--test-views",
        "4",
        "--calibration-views",
        "4",
        "--json",
        "--dump",
        s(&dump),
        "--plot",
        s(&plot),
    ]);
    let table: serde_json::Value = serde_json::from_str(&out).expect("ablation JSON");
    // The figure: a PNG of the stated size with both split colours drawn (ID blue, OOD orange).
    let png = image::open(&plot).expect("the plot is a PNG").to_rgb8();
    assert_eq!(png.dimensions(), (1500, 460));
    let count = |c: [u8; 3]| png.pixels().filter(|p| p.0 == c).count();
    assert!(count([52, 120, 200]) > 500, "ID bars drawn");
    assert!(count([225, 120, 40]) > 500, "OOD bars drawn");
    let methods: Vec<&str> = table["summaries"]
        .as_array()
        .expect("summaries")
        .iter()
        .filter_map(|m| m["method"].as_str())
        .collect();
    assert_eq!(
        methods,
        [
            "RG",
            "FG",
            "RP",
            "FP",
            "RP+ICP-geo",
            "GR",
            "RT",
            "RT+ICP",
            "EL",
            "CP",
            "GP-homo",
            "GP",
            "GP+ICP"
        ]
    );
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&dump)
        .expect("dump")
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect();
    assert_eq!(lines.len(), 13 * 2 * 4, "every method × split × view");
    // GP+ICP reads the combination `calibrate` stored (a 3-epoch network's pose may be too far
    // off for ICP on some views).
    assert!(
        lines
            .iter()
            .filter(|l| l["method"] == "GP+ICP")
            .any(|l| l["covariance"].as_array().map(Vec::len) == Some(36)),
        "GP+ICP estimates with the calibrated Σ"
    );
    let gp = lines
        .iter()
        .find(|l| l["method"] == "GP" && l["split"] == "ood")
        .expect("a GP OOD record");
    assert_eq!(gp["error"].as_array().map(Vec::len), Some(6));
    assert_eq!(gp["covariance"].as_array().map(Vec::len), Some(36));
    // The uncertainty methods alone over two dataset folders (here the same one twice: equal
    // figures, a zero-width interval).
    let out = ok(&[
        "eval",
        "ablation",
        "--data",
        s(&data),
        "--data",
        s(&data),
        "--models",
        s(&models),
        "--mode",
        "grasp-valve",
        "--test-views",
        "4",
        "--uncertainty-only",
        "--json",
    ]);
    let held: serde_json::Value = serde_json::from_str(&out).expect("ablation JSON");
    let rows = held["held_out"].as_array().expect("held-out rows");
    let methods: Vec<&str> = rows.iter().filter_map(|m| m["method"].as_str()).collect();
    assert_eq!(
        methods,
        ["RT", "RT+ICP", "EL", "CP", "GP-homo", "GP", "GP+ICP"]
    );
    let gp = rows.iter().find(|r| r["method"] == "GP").expect("GP row");
    let single = table["summaries"]
        .as_array()
        .and_then(|v| v.iter().find(|r| r["method"] == "GP"))
        .expect("GP summary");
    assert_eq!(gp["auroc"][0], single["auroc"], "same views, same figure");
    assert_eq!(gp["auroc"][1].as_f64(), Some(0.0));
    assert_eq!(held["datasets"].as_array().map(Vec::len), Some(2));
    // Refitting the GP alone keeps the network and the GP's training views.
    let refit = dir.join("refit");
    ok(&[
        "train",
        "--data",
        s(&data),
        "--refit-gp",
        s(&models),
        "--out",
        s(&refit),
        "--mode",
        "grasp-valve",
        "--inducing",
        "8",
    ]);
    let sparse = spirit_core::learned::model_file::decode(
        &std::fs::read(refit.join("grasp_valve.safetensors")).expect("refitted expert"),
    )
    .expect("refitted expert reads back");
    assert_eq!(sparse.net, expert.net, "the network is kept");
    assert_eq!(sparse.gp_train_global(), expert.gp_train_global());
    assert_eq!(sparse.gp.inducing, Some(8));
    assert!(sparse.calibration.gp_scale > 0.0);
    assert!(sparse.beta.is_none(), "β is calibrated again after a refit");
    // Bad inputs: a missing expert, a corrupt one, a dataset of another mode.
    let e = fails(&[
        "eval",
        "ablation",
        "--data",
        s(&data),
        "--models",
        s(&dir.join("none")),
        "--mode",
        "grasp-valve",
    ]);
    assert!(
        e.contains("grasp_valve expert") && e.contains("none"),
        "{e}"
    );
    std::fs::write(
        models.join("turn_valve.safetensors"),
        &bytes[..bytes.len() / 3],
    )
    .expect("cut");
    let e = fails(&[
        "eval",
        "ablation",
        "--data",
        s(&data),
        "--models",
        s(&models),
        "--mode",
        "turn-valve",
    ]);
    assert!(
        e.contains("turn_valve.safetensors") && e.contains("safetensors"),
        "{e}"
    );
    std::fs::copy(data.join("grasp_valve.spds"), data.join("pick_cage.spds")).expect("copy");
    let e = fails(&[
        "train",
        "--data",
        s(&data),
        "--out",
        s(&models),
        "--mode",
        "pick-cage",
        "--epochs",
        "1",
    ]);
    assert!(e.contains("holds mode grasp_valve"), "{e}");
    let e = fails(&[
        "train",
        "--data",
        s(&dir.join("missing")),
        "--mode",
        "pick-cage",
    ]);
    assert!(e.contains("missing") && e.contains("pick_cage.spds"), "{e}");
    for weights in ["0,1", "1,nan", "inf,1", "1", "1,2,3"] {
        let e = fails(&[
            "train",
            "--data",
            s(&data),
            "--mode",
            "grasp-valve",
            "--layer-weights",
            weights,
        ]);
        assert!(
            e.contains("--layer-weights takes two positive numbers"),
            "{weights}: {e}"
        );
    }
}

#[test]
fn the_lockstep_demo_runs_on_the_committed_learned_experts() {
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/models");
    let out = ok(&[
        "demo",
        "--lockstep",
        "--models",
        s(&models),
        "--duration",
        "6",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).expect("demo JSON");
    let frames = v["perception"]["frames"].as_u64().expect("frames");
    let failures = v["perception"]["failed"].as_u64().expect("failed");
    assert!(frames >= 40, "{v}");
    assert!(
        failures * 10 <= frames,
        "the experts estimate nominal frames: {failures}/{frames}"
    );
    // The optional ICP refinement of the regressed pose runs in the same loop.
    let out = ok(&[
        "demo",
        "--lockstep",
        "--models",
        s(&models),
        "--icp-refine",
        "--duration",
        "4",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).expect("demo JSON");
    let frames = v["perception"]["frames"].as_u64().expect("frames");
    let failures = v["perception"]["failed"].as_u64().expect("failed");
    assert!(frames >= 25 && failures * 10 <= frames, "{v}");
    let e = fails(&[
        "demo",
        "--lockstep",
        "--classical",
        "--no-icp-refine",
        "--duration",
        "1",
    ]);
    assert!(e.contains("--classical"), "{e}");
    let e = fails(&[
        "demo",
        "--lockstep",
        "--models",
        "/nonexistent/models",
        "--duration",
        "1",
    ]);
    assert!(
        e.contains("grasp_valve expert") && e.contains("/nonexistent/models"),
        "{e}"
    );
}

#[test]
fn certs_are_made_once_per_identity_and_never_overwritten_and_the_acl_prints() {
    let dir = temp_dir("certs");
    let out = ok(&[
        "certs",
        "--out",
        s(&dir),
        "--robot",
        "r1",
        "--bind",
        "alice=operator:r1",
    ]);
    assert!(out.contains("alice"), "{out}");
    for name in [
        "ca",
        "router",
        "robot-r1",
        "authority-r1",
        "operator-r1",
        "supervisor",
        "xr",
        "alice",
    ] {
        let pem = std::fs::read_to_string(dir.join(format!("{name}.pem"))).expect(name);
        assert!(pem.starts_with("-----BEGIN CERTIFICATE-----"), "{name}");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = std::fs::metadata(dir.join(format!("{name}.key")))
                .expect("key")
                .permissions()
                .mode();
            assert_eq!(mode & 0o077, 0, "{name}.key is readable by others");
        }
    }
    let err = fails(&["certs", "--out", s(&dir), "--robot", "r1"]);
    assert!(err.contains("exists"), "{err}");
    let err = fails(&["certs", "--out", s(&dir), "--robot", "r/1"]);
    assert!(err.contains("robot name"), "{err}");
    // The ACL for an mTLS router names certificates, not users.
    let acl = ok(&["router", "--print-acl", "--certificates", "--robot", "r1"]);
    let acl: serde_json::Value = serde_json::from_str(&acl).expect("JSON");
    assert_eq!(acl["subjects"][0]["cert_common_names"][0], "robot-r1");
    let _ = std::fs::remove_dir_all(&dir);
}

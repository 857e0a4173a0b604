//! The import rules of ARCHITECTURE.md that matter, checked on the sources and the dependency
//! graph rather than trusted:
//! - the pure layers of spirit-core (everything but `net`, `record`, `runtime`, `cli`) import
//!   none of `net`, `record` or `runtime`;
//! - spirit-core depends on no GUI crate;
//! - the console and the XR bridge build without candle, plotters or indicatif (the `spirit`
//!   binary's and training's dependencies);
//! - the XR bridge and the console's model and rendering use nothing of `runtime` (only the
//!   console's sources that start or record a system do).

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// `use` paths and inline paths of `text` that reach `module` of spirit-core from inside it.
fn reaches(text: &str, module: &str) -> bool {
    [
        format!("crate::{module}::"),
        format!("crate::{module}}}"),
        format!("crate::{module};"),
        format!("crate::{{{module}"),
        format!("spirit_core::{module}::"),
    ]
    .iter()
    .any(|p| text.contains(p.as_str()))
}

#[test]
fn the_pure_layers_reach_no_network_file_or_runner_module() {
    let src = root().join("core/src");
    let edges = [
        "net", "record", "runtime", "cli", "main.rs", "fuzz.rs", "lib.rs",
    ];
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    assert!(files.len() > 50, "found the sources: {}", files.len());
    let mut offenders = Vec::new();
    for file in &files {
        let rel = file.strip_prefix(&src).expect("under src");
        let top = rel.components().next().expect("a component");
        if edges.iter().any(|e| top.as_os_str() == *e) {
            continue;
        }
        let text = std::fs::read_to_string(file).expect("readable source");
        for module in ["net", "record", "runtime"] {
            if reaches(&text, module) {
                offenders.push(format!("{} uses {module}", rel.display()));
            }
        }
    }
    assert!(offenders.is_empty(), "{offenders:#?}");
}

fn normal_dependencies(package: &str) -> Vec<String> {
    let out = std::process::Command::new(env!("CARGO"))
        .args([
            "tree",
            "--offline",
            "--locked",
            "-p",
            package,
            "-e",
            "normal",
            "--prefix",
            "none",
            "--format",
            "{p}",
        ])
        .current_dir(root())
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

#[test]
fn viewers_build_without_training_plots_or_progress_bars_and_core_without_a_gui() {
    for package in ["spirit-console", "spirit-xr-bridge"] {
        let deps = normal_dependencies(package);
        assert!(
            deps.iter().any(|d| d == "spirit-core"),
            "{package}: {deps:?}"
        );
        let heavy: Vec<&String> = deps
            .iter()
            .filter(|d| d.starts_with("candle") || d.starts_with("plotters") || *d == "indicatif")
            .collect();
        assert!(heavy.is_empty(), "{package} compiles {heavy:?}");
    }
    let core = normal_dependencies("spirit-core");
    let gui: Vec<&String> = core
        .iter()
        .filter(|d| ["egui", "eframe", "wgpu", "winit", "epaint"].contains(&d.as_str()))
        .collect();
    assert!(gui.is_empty(), "spirit-core depends on {gui:?}");
}

/// Lines of the Rust files under `dir` (relative to the workspace) that name spirit-core's
/// `runtime`, in any `use` form.
fn runtime_uses(dir: &str) -> Vec<String> {
    let mut files = Vec::new();
    rust_files(&root().join(dir), &mut files);
    assert!(!files.is_empty(), "no sources under {dir}");
    let mut offenders = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).expect("readable source");
        for line in text.lines().filter(|l| {
            let code = l.split("//").next().unwrap_or("");
            code.contains("spirit_core::runtime")
                || (code.contains("spirit_core::{") && code.contains("runtime"))
        }) {
            offenders.push(format!("{}: {}", file.display(), line.trim()));
        }
    }
    offenders
}

#[test]
fn the_viewers_draw_without_the_runtime() {
    // What the bridge and the console's model draw comes from `viewer`, `lie`, `msg`, `sim` and
    // `eval`, never from the module that runs the nodes.
    let mut offenders = runtime_uses("xr-bridge/src");
    for dir in ["console/src/model", "console/src/render", "console/src/ui"] {
        offenders.extend(runtime_uses(dir));
    }
    assert!(offenders.is_empty(), "{offenders:#?}");
}

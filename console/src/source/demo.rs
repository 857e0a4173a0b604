//! [`EmbeddedDemo`]: the runtime's whole simulated system (`spirit demo`'s zenoh run) inside the
//! console process, on loopback; the console joins it through its listen endpoint like any
//! outside client.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use spirit_core::learned::model_dir;
use spirit_core::runtime::{
    BetaCalibration, DemoSetup, DemoSummary, LiveOptions, PoseEstimator, Scenario, ScenarioConfig,
    free_loopback_port, run_zenoh,
};
use spirit_core::twin::DigitalTwin;

/// A running embedded demo.
pub struct EmbeddedDemo {
    endpoint: String,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<DemoSummary, String>>>,
}

/// Reads β per mode from a calibration file (`assets/authority/beta.json`).
pub fn load_beta(path: &Path) -> Result<[f64; 4], String> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        format!(
            "reading β calibration {}: {e} (make it with `spirit calibrate`)",
            path.display()
        )
    })?;
    let cal: BetaCalibration = serde_json::from_str(&text)
        .map_err(|e| format!("{} is not a β calibration: {e}", path.display()))?;
    cal.betas().map_err(|e| format!("{}: {e}", path.display()))
}

/// The embedded demo's learned perception: the experts in `dir`, optionally refining by ICP (then
/// with the refined estimate's calibrated Σ and β).
#[derive(Debug, Clone, Copy)]
pub struct LearnedPerception<'a> {
    /// Folder of `<mode>.safetensors` experts.
    pub dir: &'a Path,
    /// The optional ICP refinement of the regressed pose.
    pub icp_refine: bool,
}

impl EmbeddedDemo {
    /// Starts `scenario` (looping its four tasks) for at most `duration_s`, with the classical
    /// perception and β from `beta_path`, or — with `models` — the learned experts of that
    /// folder and their own β. The demo also listens on `extra_listen` (the console's
    /// `--listen`), so outside clients such as `spirit-xr-bridge` can join it.
    pub fn start(
        scenario: Scenario,
        duration_s: f64,
        seed: u64,
        beta_path: &Path,
        models: Option<LearnedPerception<'_>>,
        realtime: bool,
        extra_listen: &[String],
    ) -> Result<Self, String> {
        let twin = DigitalTwin::mockup().map_err(|e| format!("twin: {e}"))?;
        let (setup, estimator): (DemoSetup, Box<dyn PoseEstimator>) = if let Some(learned) = models
        {
            let bvh = twin.bvh().map_err(|e| format!("twin: {e}"))?;
            let (mixture, beta) =
                model_dir::read_mixture(learned.dir, &twin, &bvh, learned.icp_refine)
                    .map_err(|e| e.to_string())?;
            let setup = DemoSetup::new(twin, beta).map_err(|e| format!("demo setup: {e}"))?;
            (setup, Box::new(mixture))
        } else {
            let beta = load_beta(beta_path)?;
            let setup = DemoSetup::new(twin, beta).map_err(|e| format!("demo setup: {e}"))?;
            let estimator = setup.estimator().map_err(|e| format!("estimator: {e}"))?;
            (setup, Box::new(estimator))
        };
        let port = free_loopback_port().map_err(|e| format!("no free loopback port: {e}"))?;
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let stop = Arc::new(AtomicBool::new(false));
        let options = LiveOptions {
            listen: std::iter::once(endpoint.clone())
                .chain(extra_listen.iter().cloned())
                .collect(),
            status_every_s: None,
            perception_threads: 1,
            realtime,
            record: None,
            repeat: true,
            stop: Some(Arc::clone(&stop)),
        };
        let config = ScenarioConfig::new(scenario, (duration_s * 1e9) as i64, seed);
        let thread = std::thread::Builder::new()
            .name("demo".into())
            .spawn(move || run_zenoh(&setup, &config, estimator, &options))
            .map_err(|e| format!("demo thread: {e}"))?;
        Ok(Self {
            endpoint,
            stop,
            thread: Some(thread),
        })
    }

    /// Where to connect.
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// Whether the demo is still running.
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Stops it and returns its summary.
    pub fn stop(mut self) -> Result<DemoSummary, String> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| "demo thread panicked".to_string())?,
            None => Err("demo already stopped".into()),
        }
    }
}

impl Drop for EmbeddedDemo {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

//! [`EmbeddedDemo`]: the runtime's whole simulated system (`spirit demo`'s zenoh run) inside the
//! console process, on loopback; the console joins it through its listen endpoint like any
//! outside client.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use spirit_core::runtime::{
    BetaCalibration, DemoSetup, DemoSummary, LiveOptions, Scenario, ScenarioConfig,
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

impl EmbeddedDemo {
    /// Starts `scenario` (looping its four tasks) for at most `duration_s`, with β from
    /// `beta_path`.
    pub fn start(
        scenario: Scenario,
        duration_s: f64,
        seed: u64,
        beta_path: &Path,
        realtime: bool,
    ) -> Result<Self, String> {
        let beta = load_beta(beta_path)?;
        let twin = DigitalTwin::mockup().map_err(|e| format!("twin: {e}"))?;
        let setup = DemoSetup::new(twin, beta).map_err(|e| format!("demo setup: {e}"))?;
        let estimator = setup.estimator().map_err(|e| format!("estimator: {e}"))?;
        let port = free_loopback_port().map_err(|e| format!("no free loopback port: {e}"))?;
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let stop = Arc::new(AtomicBool::new(false));
        let options = LiveOptions {
            listen: vec![endpoint.clone()],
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
            .spawn(move || run_zenoh(&setup, &config, Box::new(estimator), &options))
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

//! [`DemoSetup`]: the parts every run shares (twin, sensor, parameters), built once.

use std::sync::Arc;

use nalgebra::Isometry3;

use crate::control::{ControlLoop, ControlParams};
use crate::perception::{ClassicalEstimator, PerceptionSetupError};
use crate::sim::{
    FailureSchedule, HapticSim, OperatorParams, RobotParams, RobotSim, ScenarioConfig, SensorSim,
    Variant, start_pose,
};
use crate::task_mode::TaskMode;
use crate::twin::{Bvh, DepthCamera, DigitalTwin};

/// Voxel size of the perception pipeline in the demo (m), as in `spirit eval registration`.
pub const DEMO_VOXEL_M: f64 = 0.05;

/// The twin and every parameter of the simulated system.
pub struct DemoSetup {
    /// The twin.
    pub twin: DigitalTwin,
    /// Its ray-casting structure, shared with the sensor thread.
    pub bvh: Arc<Bvh>,
    /// `world_from_partition` per mode.
    pub world_from_partition: [Isometry3<f64>; 4],
    /// The robot's depth camera.
    pub camera: DepthCamera,
    /// The robot.
    pub robot: RobotParams,
    /// The scripted operator.
    pub operator: OperatorParams,
    /// The authority node (β per mode inside).
    pub control: ControlParams,
}

impl DemoSetup {
    /// The built-in mock-up with default parameters and the given β per mode.
    pub fn new(twin: DigitalTwin, beta: [f64; 4]) -> Result<Self, PerceptionSetupError> {
        let bvh = Arc::new(twin.bvh()?);
        let mut world_from_partition = [Isometry3::identity(); 4];
        for m in TaskMode::ALL {
            world_from_partition[m.index()] = twin.partition(m).world_from_partition;
        }
        let mut control = ControlParams::default();
        control.authority.beta = beta;
        Ok(Self {
            twin,
            bvh,
            world_from_partition,
            camera: DepthCamera::default(),
            robot: RobotParams::default(),
            operator: OperatorParams::default(),
            control,
        })
    }

    /// The classical estimator over this twin.
    pub fn estimator(&self) -> Result<ClassicalEstimator, PerceptionSetupError> {
        ClassicalEstimator::new(&self.twin, &self.bvh, DEMO_VOXEL_M)
    }

    /// Control parameters for one run: vanilla-VF ignores uncertainty
    /// ([`ControlParams::ignore_uncertainty`]), SPIRIT uses the calibrated β. The delay T comes
    /// from the scenario.
    pub fn control_for(&self, config: &ScenarioConfig) -> ControlParams {
        let mut c = self.control.clone();
        c.ignore_uncertainty = config.variant == Variant::VanillaVf;
        c.delay_ns = config.delay_ns;
        c
    }

    /// The nodes of one run starting at `start_ns`, as every runner (lockstep, the zenoh demo,
    /// the node processes) steps them, with the run's failure schedule they share.
    pub fn nodes(&self, config: &ScenarioConfig, start_ns: i64) -> Result<RunNodes, String> {
        let schedule = Arc::new(config.schedule.clone());
        Ok(RunNodes {
            robot: RobotSim::new(self.robot.clone(), &self.twin, start_ns)
                .map_err(|e| e.to_string())?,
            sensor: SensorSim::new(
                self.camera,
                Arc::clone(&self.bvh),
                Arc::clone(&schedule),
                start_ns,
                config.seed,
            ),
            haptic: HapticSim::new(self.operator_for(config), start_pose(), start_ns),
            control: ControlLoop::new(self.control_for(config), self.world_from_partition)?,
            schedule,
        })
    }

    /// Operator parameters for one run (its own tremor seed).
    pub fn operator_for(&self, config: &ScenarioConfig) -> OperatorParams {
        OperatorParams {
            seed: config.seed,
            ..self.operator
        }
    }
}

/// The stepped parts of one run.
pub struct RunNodes {
    /// The robot.
    pub robot: RobotSim,
    /// Its depth sensor.
    pub sensor: SensorSim,
    /// The haptic device and its operator.
    pub haptic: HapticSim,
    /// The authority node's loop.
    pub control: ControlLoop,
    /// The injected failures (the sensor's, the runner's monitor and fixture disturbance).
    pub schedule: Arc<FailureSchedule>,
}

//! [`ScriptedOperator`]: a simulated person on the haptic device.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::DelayLine;
use crate::authority::Twist6;
use crate::lie::{pose_error, so3_exp};

/// How the simulated operator behaves.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OperatorParams {
    /// The operator reacts to where the goal was this long ago (ns): human reaction time.
    pub reaction_ns: i64,
    /// Largest hand speed (m/s).
    pub max_speed_m_s: f64,
    /// Largest hand rotation rate (rad/s).
    pub max_rate_rad_s: f64,
    /// Proportional gain of the tracking (1/s): speed = gain × distance, then bounded.
    pub gain_per_s: f64,
    /// Standard deviation of the hand tremor added to the velocity (m/s).
    pub tremor_m_s: f64,
    /// Seed of the tremor.
    pub seed: u64,
}

impl Default for OperatorParams {
    fn default() -> Self {
        Self {
            reaction_ns: 250_000_000,
            max_speed_m_s: 0.25,
            max_rate_rad_s: 0.8,
            gain_per_s: 2.0,
            tremor_m_s: 0.005,
            seed: 0,
        }
    }
}

/// The haptic device's pose `s_h`, driven by a person tracking a goal.
#[derive(Debug, Clone)]
pub struct ScriptedOperator {
    params: OperatorParams,
    /// `world_from_hand`: where the operator commands the tool to be.
    pub world_from_hand: Isometry3<f64>,
    /// The hand's current twist `[v; ω]`.
    pub twist: Twist6,
    seen_goal: DelayLine<Isometry3<f64>>,
    rng: ChaCha8Rng,
    /// `None` when the tremor σ is zero, negative or not finite.
    tremor: Option<Normal<f64>>,
}

impl ScriptedOperator {
    /// Starts with the hand at `world_from_hand`.
    pub fn new(params: OperatorParams, world_from_hand: Isometry3<f64>) -> Self {
        let tremor = (params.tremor_m_s > 0.0)
            .then(|| Normal::new(0.0, params.tremor_m_s).ok())
            .flatten();
        Self {
            params,
            world_from_hand,
            twist: Twist6::zeros(),
            seen_goal: DelayLine::new(params.reaction_ns, 4096),
            rng: ChaCha8Rng::seed_from_u64(params.seed),
            tremor,
        }
    }

    /// Advances to `now_ns` by `dt_secs`, with the goal shown to the operator at `now_ns`
    /// (`world_from_goal`). The operator moves toward the goal it saw `reaction_ns` ago, at a speed
    /// proportional to the distance and bounded, with tremor.
    pub fn step(&mut self, now_ns: i64, world_from_goal: &Isometry3<f64>, dt_secs: f64) {
        self.seen_goal.push(now_ns, *world_from_goal);
        let Some(goal) = self.seen_goal.delayed(now_ns) else {
            self.twist = Twist6::zeros();
            return;
        };
        let e = pose_error(&self.world_from_hand, &goal);
        let bound = |v: Vector3<f64>, max: f64| {
            if v.norm() > max {
                v * (max / v.norm())
            } else {
                v
            }
        };
        let mut v = bound(
            e.fixed_rows::<3>(0) * self.params.gain_per_s,
            self.params.max_speed_m_s,
        );
        let w = bound(
            e.fixed_rows::<3>(3) * self.params.gain_per_s,
            self.params.max_rate_rad_s,
        );
        if let Some(t) = &self.tremor {
            v += Vector3::new(
                t.sample(&mut self.rng),
                t.sample(&mut self.rng),
                t.sample(&mut self.rng),
            );
        }
        self.twist = Twist6::new(v.x, v.y, v.z, w.x, w.y, w.z);
        let rotation = UnitQuaternion::from_rotation_matrix(&so3_exp(&(w * dt_secs)))
            * self.world_from_hand.rotation;
        self.world_from_hand = Isometry3::from_parts(
            Translation3::from(self.world_from_hand.translation.vector + v * dt_secs),
            rotation,
        );
    }
}

//! Authority benchmarks (issue #3): `cargo bench -p spirit-core --bench authority`.
//! One decision per 1 kHz control tick must stay far below the tick: the goal is ≤ 20 µs p99.

use std::time::Instant;

use nalgebra::{Matrix6, Vector6};
use spirit_core::authority::{
    Authority, AuthorityConfig, AuthorityInput, AuthorityRule, EstimateInput, PedalRequest,
    UncertaintyMetric, WrenchLimits, blend_wrench,
};
use spirit_core::eval::registration::quantile;
use spirit_core::task_mode::TaskMode;

fn main() {
    let mut authority = Authority::new(AuthorityConfig {
        beta: [0.01; 4],
        metric: UncertaintyMetric::Trace,
        staleness_ns: 200_000_000,
        future_tolerance_ns: 10_000_000,
        hysteresis: None,
        rule: AuthorityRule::default(),
        frame_tolerance_ns: None,
    })
    .expect("valid config");
    let limits = WrenchLimits {
        max_force_n: 60.0,
        max_torque_nm: 6.0,
    };
    let n = 200_000;
    let mut samples = Vec::with_capacity(n);
    let mut events = 0usize;
    for k in 0..n {
        let now_ns = k as i64 * 1_000_000;
        // A fresh estimate every 33 ms whose uncertainty crosses β now and then.
        let stamp_ns = now_ns - (k as i64 % 33) * 1_000_000;
        let trace = 0.005 + 0.01 * ((k as f64) * 1e-3).sin().abs();
        let mut covariance = Matrix6::identity() * (trace / 6.0);
        covariance[(0, 1)] = 1e-6;
        covariance[(1, 0)] = 1e-6;
        let estimate = EstimateInput {
            stamp_ns,
            mode: TaskMode::GraspValve,
            covariance,
            perception_error: None,
        };
        let t = Instant::now();
        let (decision, ev) = authority.decide(&AuthorityInput {
            now_ns,
            estimate: Some(&estimate),
            task_mode: Some(TaskMode::GraspValve),
            pedal: PedalRequest::None,
            interlock: None,
            newest_frame_ns: None,
        });
        let wrench = blend_wrench(
            decision.alpha,
            &Vector6::repeat(1.0),
            &Vector6::repeat(2.0),
            &limits,
        );
        samples.push(t.elapsed().as_secs_f64() * 1e6);
        events += ev.len();
        std::hint::black_box(wrench);
    }
    println!(
        "authority decide + blend, {n} ticks: p50 {:.2} µs  p99 {:.2} µs  max {:.2} µs  ({events} α changes)",
        quantile(&samples, 0.5),
        quantile(&samples, 0.99),
        quantile(&samples, 1.0)
    );
}

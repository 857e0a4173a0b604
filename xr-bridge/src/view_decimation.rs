//! View-dependent decimation: when a headset can take fewer points than a cloud holds, it gets
//! the points inside its field of view first, nearer ones before farther ones, then the rest
//! (nearest first) — from the head pose its View messages report. Chosen points keep the
//! cloud's own order (the sensor's scan order), which is what keeps coding 2's steps small.
//!
//! Pure: no I/O, no clock (the session decides whether a head pose is fresh enough to use).

use nalgebra::{Isometry3, Point3};

use crate::protocol::GridCloud;

/// `tan` of half the horizontal field of view the bridge assumes: 110° (a Quest 3's; a
/// HoloLens 2 sees 43°), so a head that turns during one cloud period still sees no hole.
pub const TAN_HALF_HORIZONTAL: f32 = 1.428;

/// `tan` of half the vertical field of view: 96°.
pub const TAN_HALF_VERTICAL: f32 = 1.111;

/// Nearest distance drawn (m): HoloLens 2 clips at 0.1 m (WebXR's default depthNear).
pub const NEAR_M: f32 = 0.1;

/// Farthest distance that counts as in view (m).
pub const FAR_M: f32 = 50.0;

/// What every point outside the view is ranked behind (m): farther than any point in view.
const OUTSIDE_RANK_M: f32 = 1.0e6;

/// A head's view of one cloud: the cloud's frame as the head sees it (WebXR's viewer space:
/// x right, y up, looking along −z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadView {
    head_from_cloud: Isometry3<f32>,
}

impl HeadView {
    /// The view from `world_from_head` of a cloud placed at `world_from_cloud`.
    pub fn new(world_from_head: &Isometry3<f64>, world_from_cloud: &Isometry3<f64>) -> Self {
        Self {
            head_from_cloud: (world_from_head.inverse() * world_from_cloud).cast::<f32>(),
        }
    }

    /// Whether `p_in_cloud` is inside the view's frustum.
    pub fn sees(&self, p_in_cloud: &Point3<f32>) -> bool {
        let p = self.head_from_cloud * p_in_cloud;
        let depth = -p.z;
        (NEAR_M..=FAR_M).contains(&depth)
            && p.x.abs() <= depth * TAN_HALF_HORIZONTAL
            && p.y.abs() <= depth * TAN_HALF_VERTICAL
    }

    /// The point's rank: its distance from the head (m) if the head sees it, else that plus
    /// [`OUTSIDE_RANK_M`]. Lower goes first.
    pub fn rank(&self, p_in_cloud: &Point3<f32>) -> f32 {
        let p = self.head_from_cloud * p_in_cloud;
        let distance = p.coords.norm();
        if self.sees(p_in_cloud) {
            distance
        } else {
            OUTSIDE_RANK_M + distance
        }
    }
}

/// The indices of the `budget` best-ranked points of `cloud` as `view` sees them, in the
/// cloud's order. Every point when they fit. O(n): one rank per point and a selection, no sort.
pub fn choose(cloud: &GridCloud, budget: usize, view: &HeadView) -> Vec<usize> {
    let n = cloud.len();
    if budget >= n {
        return (0..n).collect();
    }
    if budget == 0 {
        return Vec::new();
    }
    let mut ranked: Vec<(f32, u32)> = (0..n)
        .filter_map(|i| cloud.point(i).map(|p| (view.rank(&p), i as u32)))
        .collect();
    ranked.select_nth_unstable_by(budget - 1, |a, b| a.0.total_cmp(&b.0));
    let mut keep = vec![false; n];
    for &(_, i) in ranked.iter().take(budget) {
        if let Some(k) = keep.get_mut(i as usize) {
            *k = true;
        }
    }
    keep.iter()
        .enumerate()
        .filter_map(|(i, &k)| k.then_some(i))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    /// A 2 m × 2 m floor of points every 2 cm around the world origin (z = 0).
    fn floor() -> GridCloud {
        let mut points = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                points.push(Point3::new(
                    i as f32 * 0.02 - 1.0,
                    j as f32 * 0.02 - 1.0,
                    0.0,
                ));
            }
        }
        GridCloud::from_points(&points, None)
    }

    /// A head at `at` looking along `+x` of the world, level (WebXR viewer: −z forward, y up).
    fn head_at(at: Vector3<f64>) -> Isometry3<f64> {
        // Columns: head x (right) = world −y, head y (up) = world z, head z (back) = world −x.
        let r = nalgebra::Matrix3::new(0.0, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        let rotation = UnitQuaternion::from_matrix(&r);
        Isometry3::from_parts(Translation3::from(at), rotation)
    }

    #[test]
    fn the_head_sees_ahead_and_not_behind() {
        let view = HeadView::new(
            &head_at(Vector3::new(0.0, 0.0, 1.6)),
            &Isometry3::identity(),
        );
        assert!(
            view.sees(&Point3::new(2.0, 0.0, 0.0)),
            "ahead, 39° below eye level"
        );
        assert!(
            !view.sees(&Point3::new(1.0, 0.0, 0.0)),
            "58° below, outside 48°"
        );
        assert!(!view.sees(&Point3::new(-1.0, 0.0, 0.0)), "behind");
        assert!(
            !view.sees(&Point3::new(0.05, 0.0, 1.6)),
            "nearer than the near plane"
        );
        assert!(
            !view.sees(&Point3::new(1.0, 3.0, 1.6)),
            "72° to the side, outside 55°"
        );
        assert!(view.sees(&Point3::new(1.0, 1.2, 1.6)), "50° to the side");
    }

    #[test]
    fn a_small_budget_goes_to_the_nearest_points_in_view() {
        let cloud = floor();
        // Standing at the floor's −x edge, looking across it along +x.
        let view = HeadView::new(
            &head_at(Vector3::new(-1.2, 0.0, 1.6)),
            &Isometry3::identity(),
        );
        let chosen = choose(&cloud, 2000, &view);
        assert_eq!(chosen.len(), 2000);
        assert!(chosen.windows(2).all(|w| w[0] < w[1]), "cloud order kept");
        let seen = chosen
            .iter()
            .filter(|&&i| view.sees(&cloud.point(i).unwrap()))
            .count();
        assert_eq!(seen, 2000, "all in view");
        // Every chosen point is at least as near as every point left out that the head sees.
        let farthest_chosen = chosen
            .iter()
            .map(|&i| view.rank(&cloud.point(i).unwrap()))
            .fold(0.0_f32, f32::max);
        let nearest_left = (0..cloud.len())
            .filter(|i| !chosen.contains(i))
            .map(|i| view.rank(&cloud.point(i).unwrap()))
            .fold(f32::INFINITY, f32::min);
        assert!(farthest_chosen <= nearest_left);
    }

    #[test]
    fn points_out_of_view_follow_those_in_view() {
        let cloud = floor();
        // In the floor's middle, 0.5 m up, looking along +x: half the floor is behind.
        let view = HeadView::new(
            &head_at(Vector3::new(0.0, 0.0, 0.5)),
            &Isometry3::identity(),
        );
        let in_view = (0..cloud.len())
            .filter(|&i| view.sees(&cloud.point(i).unwrap()))
            .count();
        assert!(in_view > 1000 && in_view < 9000, "{in_view}");
        let chosen = choose(&cloud, in_view + 100, &view);
        let seen = chosen
            .iter()
            .filter(|&&i| view.sees(&cloud.point(i).unwrap()))
            .count();
        assert_eq!(seen, in_view, "every point in view, then 100 behind");
    }

    #[test]
    fn budgets_at_the_edges() {
        let cloud = floor();
        let view = HeadView::new(
            &head_at(Vector3::new(0.0, 0.0, 1.6)),
            &Isometry3::identity(),
        );
        assert!(choose(&cloud, 0, &view).is_empty());
        assert_eq!(choose(&cloud, cloud.len(), &view).len(), cloud.len());
        assert_eq!(choose(&cloud, usize::MAX, &view).len(), cloud.len());
        assert!(choose(&GridCloud::from_points(&[], None), 10, &view).is_empty());
    }

    #[test]
    fn the_cloud_frame_is_honoured() {
        // A floor placed 10 m along +x: seen from a head at the origin looking +x.
        let world_from_cloud = Isometry3::translation(10.0, 0.0, 0.0);
        let view = HeadView::new(&head_at(Vector3::new(0.0, 0.0, 1.6)), &world_from_cloud);
        assert!(view.sees(&Point3::new(-0.99, 0.0, 0.0)));
        // … and from behind it, nothing is seen.
        let behind = HeadView::new(&head_at(Vector3::new(20.0, 0.0, 1.6)), &world_from_cloud);
        assert!(!behind.sees(&Point3::new(0.0, 0.0, 0.0)));
    }
}

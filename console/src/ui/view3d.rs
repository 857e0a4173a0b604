//! The 3D view: builds the renderer's layers from the model, handles the camera, and hands a
//! paint callback to egui.
//!
//! Layers: 0 the twin and the ground grid (built once), 1 the clouds (rebuilt when a cloud or an
//! estimate arrives or the colouring changes), 2 poses and covariance glyphs (every frame: small).

use std::sync::Arc;

use eframe::egui;
use eframe::egui_wgpu;
use nalgebra::{Isometry3, Point3, Vector3};
use spirit_core::cloud::NearestTree;
use spirit_core::task_mode::TaskMode;

use super::theme;
use super::{ColorMode, ViewSettings};
use crate::model::{ConsoleModel, estimate_glyphs};
use crate::render::{
    CameraPreset, MeshVertex, OrbitCamera, PointVertex, SceneDrawData, View3dCallback, ViewFrame,
};

/// Residual colour scale: 0 → green … this distance (m) → red.
const RESIDUAL_FULL_M: f64 = 0.05;
/// Length of drawn pose axes (m).
const AXIS_M: f64 = spirit_core::viewer::GLYPH_AXIS_M;

fn p32(p: &Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

/// Cached layers of one view.
pub struct View3d {
    /// The view id in the renderer.
    pub id: u64,
    twin_layer: Arc<SceneDrawData>,
    cloud_layer: Arc<SceneDrawData>,
    cloud_key: Option<(u64, ColorMode, [bool; 3], Option<usize>)>,
    point_budget: Option<usize>,
    render_scale: f32,
    cloud_generation: u64,
    overlay_generation: u64,
    residual_trees: [Option<Arc<NearestTree>>; 4],
    /// Points in the cloud layer (for the UI and benchmarks).
    pub cloud_points: usize,
    /// Points the cloud layer would hold without a budget.
    pub cloud_points_available: usize,
}

impl View3d {
    /// A view over `model`'s twin.
    pub fn new(id: u64, model: &ConsoleModel) -> Self {
        Self {
            id,
            twin_layer: Arc::new(twin_layer(model)),
            cloud_layer: Arc::new(SceneDrawData::default()),
            cloud_key: None,
            point_budget: None,
            render_scale: 1.0,
            cloud_generation: 0,
            overlay_generation: 0,
            residual_trees: Default::default(),
            cloud_points: 0,
            cloud_points_available: 0,
        }
    }

    /// Rebuilds the cloud layer on the next frame: the model shown changed (another robot's,
    /// whose cloud generation may equal the one drawn).
    pub fn forget_cloud(&mut self) {
        self.cloud_key = None;
    }

    /// Draws at most `budget` points of the clouds (an even stride over each), or all (`None`):
    /// the frame pacer's last resort on a slow adapter.
    pub fn set_point_budget(&mut self, budget: Option<usize>) {
        self.point_budget = budget;
    }

    /// Renders the view at `scale` of its pixels per axis (clamped to 0.25–1) and stretches it
    /// over its rectangle: the frame pacer's lever on a software rasteriser, whose cost follows
    /// the pixels. Point sprites keep their size on screen.
    pub fn set_render_scale(&mut self, scale: f32) {
        self.render_scale = if scale.is_finite() {
            scale.clamp(0.25, 1.0)
        } else {
            1.0
        };
    }

    /// The resolution scale per axis the view renders at.
    pub fn render_scale(&self) -> f32 {
        self.render_scale
    }

    fn residual_tree(&mut self, model: &ConsoleModel, mode: TaskMode) -> Arc<NearestTree> {
        let slot = &mut self.residual_trees[mode.index()];
        Arc::clone(slot.get_or_insert_with(|| {
            Arc::new(NearestTree::build(
                &model.twin.partition_in_world[mode.index()],
            ))
        }))
    }

    fn update_cloud_layer(&mut self, model: &ConsoleModel, settings: &ViewSettings) {
        let toggles = [
            settings.show_sensor,
            settings.show_aligned,
            settings.show_partition,
        ];
        let key = (
            model.scene.cloud_generation,
            settings.color_mode,
            toggles,
            self.point_budget,
        );
        if self.cloud_key == Some(key) {
            return;
        }
        self.cloud_key = Some(key);
        let mode = model.scene.mode();
        let available = usize::from(settings.show_partition)
            * mode.map_or(0, |m| model.twin.partition_in_world[m.index()].len())
            + usize::from(settings.show_sensor) * model.scene.cloud.as_ref().map_or(0, |c| c.len())
            + usize::from(settings.show_aligned)
                * model.scene.registered_cloud.as_ref().map_or(0, |c| c.len());
        self.cloud_points_available = available;
        let stride = self
            .point_budget
            .map_or(1, |b| available.div_ceil(b.max(1)).max(1));
        // The old layer is on the GPU already: free it before building the next, so a 1 M-point
        // cloud is held once, not twice.
        self.cloud_layer = Arc::new(SceneDrawData::default());
        let mut data = SceneDrawData::default();
        data.points.reserve_exact(available / stride + 1);
        let height = |p: &Point3<f64>| theme::ramp(p.z / 3.0);
        if settings.show_partition
            && let Some(mode) = mode
        {
            for q in model.twin.partition_in_world[mode.index()]
                .iter()
                .step_by(stride)
            {
                data.points.push(PointVertex {
                    position_in_world: p32(q),
                    color: theme::PARTITION,
                });
            }
        }
        if settings.show_sensor
            && let Some((cloud, world_from_sensor)) = model.scene.sensor_placement()
        {
            for p in cloud
                .points()
                .iter()
                .step_by(stride)
                .map(|p| world_from_sensor * p)
            {
                let p = &p;
                let color = match settings.color_mode {
                    ColorMode::Height => height(p),
                    ColorMode::Source => theme::SENSOR_CLOUD,
                    ColorMode::Residual => [110, 110, 110, 255],
                };
                data.points.push(PointVertex {
                    position_in_world: p32(p),
                    color,
                });
            }
        }
        if settings.show_aligned
            && let (Some((cloud, world_from_sensor)), Some(e)) = (
                model.scene.aligned_placement(),
                model.scene.estimate.as_ref(),
            )
        {
            let tree = (settings.color_mode == ColorMode::Residual)
                .then(|| self.residual_tree(model, e.input.mode));
            for p in cloud
                .points()
                .iter()
                .step_by(stride)
                .map(|p| world_from_sensor * p)
            {
                let p = &p;
                let color = match settings.color_mode {
                    ColorMode::Height => height(p),
                    ColorMode::Source => theme::ALIGNED_CLOUD,
                    ColorMode::Residual => {
                        let d = tree
                            .as_ref()
                            .and_then(|t| t.nearest(p))
                            .map_or(f64::INFINITY, |n| n.distance_sq.sqrt());
                        theme::ramp(0.5 + 0.5 * (d / RESIDUAL_FULL_M).min(1.0))
                    }
                };
                data.points.push(PointVertex {
                    position_in_world: p32(p),
                    color,
                });
            }
        }
        self.cloud_points = data.points.len();
        self.cloud_layer = Arc::new(data);
        self.cloud_generation += 1;
    }

    /// The paint callback for this frame, for a view of `size_px` physical pixels (rendered at
    /// the view's resolution scale of them).
    pub fn callback(
        &mut self,
        model: &ConsoleModel,
        settings: &ViewSettings,
        size_px: [u32; 2],
        pixels_per_point: f32,
    ) -> View3dCallback {
        self.update_cloud_layer(model, settings);
        self.overlay_generation += 1;
        let overlay = Arc::new(overlay_layer(model, settings));
        let aspect = f64::from(size_px[0].max(1)) / f64::from(size_px[1].max(1));
        let scale = self.render_scale;
        let render_px = size_px.map(|n| ((n as f32 * scale).round() as u32).max(1));
        let twin = if settings.show_twin {
            Arc::clone(&self.twin_layer)
        } else {
            Arc::new(grid_only())
        };
        View3dCallback {
            view_id: self.id,
            layers: vec![
                (u64::from(settings.show_twin), twin),
                (self.cloud_generation, Arc::clone(&self.cloud_layer)),
                (self.overlay_generation, overlay),
            ],
            frame: ViewFrame {
                clip_from_world: settings.camera.clip_from_world(aspect),
                size_px: render_px,
                point_radius_px: settings.point_radius * pixels_per_point * scale,
            },
            background: theme::VIEW_BACKGROUND,
        }
    }

    /// Draws the view into `ui` filling the available space; orbit (drag), pan (right/middle
    /// drag or shift-drag), zoom (scroll) update `settings.camera`.
    pub fn show(&mut self, ui: &mut egui::Ui, model: &ConsoleModel, settings: &mut ViewSettings) {
        ui.horizontal_wrapped(|ui| {
            ui.label("camera:");
            for preset in CameraPreset::ALL {
                if ui.button(preset.label()).clicked() {
                    let target = model
                        .scene
                        .fixture_target()
                        .map_or(settings.camera.target_in_world, |t| {
                            Point3::from(t.translation.vector)
                        });
                    let sensor = model.scene.robot.as_ref().map(|r| r.world_from_sensor);
                    settings.camera = OrbitCamera::preset(preset, target, sensor.as_ref());
                }
            }
            ui.separator();
            ui.label("colour:");
            for mode in ColorMode::ALL {
                ui.selectable_value(&mut settings.color_mode, mode, mode.label());
            }
            ui.separator();
            let label = ui.label("k-σ:");
            ui.add(
                egui::DragValue::new(&mut settings.sigma_k)
                    .range(super::SIGMA_K_RANGE)
                    .speed(0.05),
            )
            .labelled_by(label.id);
            ui.separator();
            ui.checkbox(&mut settings.show_sensor, "sensor");
            ui.checkbox(&mut settings.show_aligned, "registered");
            ui.checkbox(&mut settings.show_partition, "partition");
            ui.checkbox(&mut settings.show_twin, "twin");
            if self.render_scale < 1.0 {
                ui.label(
                    egui::RichText::new(format!(
                        "3D at {:.0} % resolution (CPU budget)",
                        self.render_scale * 100.0
                    ))
                    .color(theme::ALARM),
                );
            }
            if self.cloud_points < self.cloud_points_available {
                ui.label(
                    egui::RichText::new(format!(
                        "drawing {}k of {}k points (CPU budget)",
                        self.cloud_points / 1000,
                        self.cloud_points_available / 1000
                    ))
                    .color(theme::ALARM),
                );
            } else {
                ui.label(
                    egui::RichText::new(format!("{} pts", self.cloud_points)).color(theme::MUTED),
                );
            }
        });
        let (rect, response) =
            ui.allocate_exact_size(ui.available_size(), egui::Sense::click_and_drag());
        let drag = response.drag_delta();
        let pan = response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
            || (response.dragged() && ui.input(|i| i.modifiers.shift));
        if pan {
            let scale = settings.camera.distance_m / f64::from(rect.height().max(1.0));
            settings
                .camera
                .pan(-f64::from(drag.x) * scale, f64::from(drag.y) * scale);
        } else if response.dragged() {
            settings
                .camera
                .orbit(-f64::from(drag.x) * 0.01, f64::from(drag.y) * 0.01);
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                settings.camera.zoom((-f64::from(scroll) * 0.002).exp());
            }
        }
        let ppp = ui.ctx().pixels_per_point();
        let size_px = [
            (rect.width() * ppp).round().max(1.0) as u32,
            (rect.height() * ppp).round().max(1.0) as u32,
        ];
        let callback = self.callback(model, settings, size_px, ppp);
        ui.painter()
            .add(egui_wgpu::Callback::new_paint_callback(rect, callback));
    }
}

fn grid_only() -> SceneDrawData {
    let mut d = SceneDrawData::default();
    grid(&mut d);
    d
}

fn grid(d: &mut SceneDrawData) {
    for i in -10..=10 {
        let v = f64::from(i) * 0.5;
        d.line([v as f32, -5.0, 0.0], [v as f32, 5.0, 0.0], theme::GRID);
        d.line([-5.0, v as f32, 0.0], [5.0, v as f32, 0.0], theme::GRID);
    }
}

fn twin_layer(model: &ConsoleModel) -> SceneDrawData {
    let mut d = grid_only();
    for (corners, normal) in model.twin.triangles.iter() {
        let n = [normal.x as f32, normal.y as f32, normal.z as f32];
        for c in corners {
            d.triangles.push(MeshVertex {
                position_in_world: p32(c),
                normal_in_world: n,
                color: theme::TWIN_MESH,
            });
        }
    }
    d
}

/// Axes of `pose`; `brightness` (0–255) dims secondary frames (the view is opaque: no alpha).
fn axes(d: &mut SceneDrawData, pose: &Isometry3<f64>, length_m: f64, brightness: u8) {
    let o = Point3::from(pose.translation.vector);
    for (i, dir) in [Vector3::x(), Vector3::y(), Vector3::z()]
        .iter()
        .enumerate()
    {
        let tip = o + pose.rotation * dir * length_m;
        let mut c = theme::AXES[i];
        for v in &mut c[..3] {
            *v = (u16::from(*v) * u16::from(brightness) / 255) as u8;
        }
        d.line(p32(&o), p32(&tip), c);
    }
}

fn overlay_layer(model: &ConsoleModel, settings: &ViewSettings) -> SceneDrawData {
    let mut d = SceneDrawData::default();
    let scene = &model.scene;
    let teleop = scene
        .authority
        .as_ref()
        .is_none_or(crate::model::AuthorityView::is_teleop);
    let glyph = theme::rgba(if teleop { theme::TELEOP } else { theme::ASSIST });
    if let Some(r) = &scene.robot {
        axes(&mut d, &r.world_from_tool, AXIS_M, 255);
        axes(&mut d, &r.world_from_sensor, AXIS_M * 0.6, 160);
        // The floating base: a cross at its hover offset above the tool's column.
        let base = r.base_in_world();
        for dir in [Vector3::x(), Vector3::y()] {
            d.line(
                p32(&(base - dir * 0.3)),
                p32(&(base + dir * 0.3)),
                theme::BASE,
            );
        }
        let tool = Point3::from(r.world_from_tool.translation.vector);
        d.line(p32(&base), p32(&tool), [120, 100, 150, 255]);
    }
    if let Some(w) = scene.perceived_world_from_partition() {
        axes(&mut d, &w, AXIS_M * 1.5, 200);
    }
    if let (Some(target), Some(e)) = (scene.fixture_target(), scene.estimate.as_ref()) {
        axes(&mut d, &target, AXIS_M, 255);
        // The authority side's glyphs while its `scene` is current, else derived here.
        let glyphs = match scene.published_glyphs(settings.sigma_k) {
            Some(published) => published.map(|g| (g.translation, g.rotation)),
            None if e.glyph_error.is_none() => {
                let partition = scene
                    .perceived_world_from_partition()
                    .unwrap_or_else(Isometry3::identity);
                estimate_glyphs(
                    &e.input.covariance,
                    &partition,
                    &target,
                    AXIS_M,
                    settings.sigma_k,
                )
                .ok()
            }
            None => None,
        };
        if let Some((ell, rings)) = glyphs {
            for (a, b) in [(0, 1), (1, 2), (0, 2)] {
                let ring: Vec<[f32; 3]> = ell.principal_ring(a, b, 48).iter().map(p32).collect();
                d.line_loop(&ring, glyph);
            }
            for ell in &rings {
                // The ellipse lies in the plane normal to axis i: its two largest axes.
                let mut order = [0, 1, 2];
                order.sort_by(|&x, &y| ell.radii_m[y].total_cmp(&ell.radii_m[x]));
                let ring: Vec<[f32; 3]> = ell
                    .principal_ring(order[0], order[1], 32)
                    .iter()
                    .map(p32)
                    .collect();
                d.line_loop(&ring, glyph);
            }
        }
    }
    d
}

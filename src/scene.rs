//! Foxglove scene messages (`foxglove.SceneUpdate`, JSON encoding) so a run opens in
//! Foxglove's 3D panel: arena, obstacles, goals, robots and objects.

use mechanics::geometry::transform;
use mechanics::P2;
use protocol::scenario::{Bumper, Scenario};
use protocol::{TaskKind, WorldFrame};
use serde::Serialize;
use serde_json::{json, Value};

pub const SCHEMA_NAME: &str = "foxglove.SceneUpdate";
pub const TOPIC: &str = "/scene";

/// A permissive JSON Schema of `foxglove.SceneUpdate`: Foxglove picks the renderer by the
/// schema name; the schema documents the fields this recorder writes.
pub fn schema() -> Value {
    let vec3 = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}});
    let color = json!({"type": "object", "properties": {"r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"}, "a": {"type": "number"}}});
    json!({
        "title": SCHEMA_NAME,
        "type": "object",
        "properties": {
            "deletions": {"type": "array", "items": {"type": "object"}},
            "entities": {"type": "array", "items": {
                "type": "object",
                "properties": {
                    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
                    "frame_id": {"type": "string"},
                    "id": {"type": "string"},
                    "lifetime": {"type": "object"},
                    "frame_locked": {"type": "boolean"},
                    "metadata": {"type": "array"},
                    "arrows": {"type": "array"}, "cubes": {"type": "array"}, "spheres": {"type": "array"},
                    "cylinders": {"type": "array", "items": {"type": "object", "properties": {"size": vec3, "color": color}}},
                    "lines": {"type": "array", "items": {"type": "object", "properties": {"points": {"type": "array", "items": vec3}, "color": color}}},
                    "triangles": {"type": "array"}, "texts": {"type": "array"}, "models": {"type": "array"}
                }
            }}
        }
    })
}

// The scene's parts as typed records: serialized straight to JSON (a frame's scene is
// built for every frame of a run, so no `serde_json::Value` maps on this path).

#[derive(Serialize, Clone, Copy)]
struct Vec3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize, Clone, Copy)]
struct Quat {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize, Clone, Copy)]
struct Pose {
    position: Vec3,
    orientation: Quat,
}

#[derive(Serialize, Clone, Copy)]
struct Rgba {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

#[derive(Serialize, Clone, Copy, Default)]
struct Stamp {
    sec: u64,
    nsec: u64,
}

#[derive(Serialize)]
struct Line {
    #[serde(rename = "type")]
    kind: u8,
    pose: Pose,
    thickness: f64,
    scale_invariant: bool,
    points: Vec<Vec3>,
    color: Rgba,
    colors: [Rgba; 0],
    indices: [u32; 0],
}

/// A cylinder, cube or sphere (their records have the same fields).
#[derive(Serialize)]
struct Solid {
    pose: Pose,
    size: Vec3,
    #[serde(skip_serializing_if = "Option::is_none")]
    bottom_scale: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    top_scale: Option<f64>,
    color: Rgba,
}

#[derive(Serialize)]
struct Arrow {
    pose: Pose,
    shaft_length: f64,
    shaft_diameter: f64,
    head_length: f64,
    head_diameter: f64,
    color: Rgba,
}

#[derive(Serialize, Default)]
struct Entity {
    timestamp: Stamp,
    frame_id: &'static str,
    id: String,
    lifetime: Stamp,
    frame_locked: bool,
    metadata: [u8; 0],
    arrows: Vec<Arrow>,
    cubes: Vec<Solid>,
    spheres: Vec<Solid>,
    cylinders: Vec<Solid>,
    lines: Vec<Line>,
    triangles: [u8; 0],
    texts: [u8; 0],
    models: [u8; 0],
}

/// One `foxglove.SceneUpdate`.
#[derive(Serialize)]
pub struct SceneUpdate {
    deletions: [u8; 0],
    entities: Vec<Entity>,
}

impl SceneUpdate {
    fn of(entities: Vec<Entity>) -> Self {
        SceneUpdate { deletions: [], entities }
    }
}

fn stamp(t: f64) -> Stamp {
    let ns = (t.max(0.0) * 1e9).round() as u64;
    Stamp { sec: ns / 1_000_000_000, nsec: ns % 1_000_000_000 }
}

fn pose(x: f64, y: f64, z: f64, theta: f64) -> Pose {
    let (s, c) = (theta / 2.0).sin_cos();
    Pose { position: Vec3 { x, y, z }, orientation: Quat { x: 0.0, y: 0.0, z: s, w: c } }
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Rgba {
    Rgba { r, g, b, a }
}

fn line_loop(points: &[P2], z: f64, color: Rgba, thickness: f64) -> Line {
    Line {
        kind: 1, // LINE_LOOP
        pose: pose(0.0, 0.0, 0.0, 0.0),
        thickness,
        scale_invariant: false,
        points: points.iter().map(|p| Vec3 { x: p[0], y: p[1], z }).collect(),
        color,
        colors: [],
        indices: [],
    }
}

fn entity(id: &str, t: f64) -> Entity {
    Entity { timestamp: stamp(t), frame_id: "world", id: id.to_string(), ..Default::default() }
}

/// The static part: arena outline and obstacles.
pub fn static_scene(sc: &Scenario) -> SceneUpdate {
    let [x0, x1] = sc.arena.x;
    let [y0, y1] = sc.arena.y;
    let mut lines = vec![line_loop(&[[x0, y0], [x1, y0], [x1, y1], [x0, y1]], 0.0, rgba(0.6, 0.6, 0.6, 1.0), 0.01)];
    for o in &sc.obstacles {
        lines.push(line_loop(&o.outline(), 0.05, rgba(0.3, 0.3, 0.3, 1.0), 0.01));
    }
    SceneUpdate::of(vec![Entity { lines, ..entity("arena", 0.0) }])
}

/// Goals of the task, as rings: robot goals (goto), object targets (swarm; the active
/// one brighter).
pub fn goals(kind: &TaskKind, t: f64) -> Option<SceneUpdate> {
    let (points, tol, active): (Vec<[f64; 2]>, f64, Option<usize>) = match kind {
        TaskKind::Goto { goals, tolerance_m, .. } => (goals.iter().map(|g| [g.x, g.y]).collect(), *tolerance_m, None),
        TaskKind::Swarm { targets, tolerance_m, active, .. } => (targets.clone(), *tolerance_m, Some(*active)),
        _ => return None,
    };
    let ring = mechanics::shapes::regular_polygon(24, tol);
    let lines: Vec<Line> = points
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let a = if active.is_none_or(|k| k == i) { 1.0 } else { 0.35 };
            line_loop(&transform(&ring, g[0], g[1], 0.0), 0.001, rgba(0.1, 0.7, 0.2, a), 0.006)
        })
        .collect();
    Some(SceneUpdate::of(vec![Entity { lines, ..entity("goals", t) }]))
}

/// The task density as its 1σ and 2σ ellipses and its centre.
pub fn density(d: &protocol::Density) -> SceneUpdate {
    let (s, c) = d.theta.sin_cos();
    let ellipse = |k: f64| -> Vec<P2> {
        (0..48)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / 48.0;
                let (a, b) = (k * d.sigma_x * t.cos(), k * d.sigma_y * t.sin());
                [d.center[0] + c * a - s * b, d.center[1] + s * a + c * b]
            })
            .collect()
    };
    let lines = vec![
        line_loop(&ellipse(1.0), 0.002, rgba(0.6, 0.2, 0.8, 0.9), 0.004),
        line_loop(&ellipse(2.0), 0.002, rgba(0.6, 0.2, 0.8, 0.4), 0.003),
    ];
    let spheres = vec![Solid {
        pose: pose(d.mean[0], d.mean[1], 0.01, 0.0),
        size: Vec3 { x: 0.03, y: 0.03, z: 0.03 },
        bottom_scale: None,
        top_scale: None,
        color: rgba(0.6, 0.2, 0.8, 1.0),
    }];
    SceneUpdate::of(vec![Entity { lines, spheres, ..entity("density", d.time_s) }])
}

/// Robots and objects of one frame.
pub fn bodies(sc: &Scenario, outlines: &[Vec<P2>], f: &WorldFrame) -> SceneUpdate {
    let m = &sc.robot_model;
    let mut cylinders = Vec::with_capacity(f.robots.len());
    let mut arrows = Vec::with_capacity(f.robots.len());
    let mut cubes = Vec::new();
    for r in &f.robots {
        let p = r.pose;
        cylinders.push(Solid {
            pose: pose(p.x, p.y, m.height / 2.0, p.theta),
            size: Vec3 { x: 2.0 * m.body_radius, y: 2.0 * m.body_radius, z: m.height },
            bottom_scale: Some(1.0),
            top_scale: Some(1.0),
            color: rgba(0.15, 0.4, 0.9, 0.9),
        });
        arrows.push(Arrow {
            pose: pose(p.x, p.y, m.height + 0.002, p.theta),
            shaft_length: m.body_radius,
            shaft_diameter: 0.006,
            head_length: 0.012,
            head_diameter: 0.015,
            color: rgba(1.0, 1.0, 1.0, 1.0),
        });
        if let Bumper::Flat { width, offset, thickness } = &m.bumper {
            let (s, c) = p.theta.sin_cos();
            let d = offset - thickness / 2.0;
            cubes.push(Solid {
                pose: pose(p.x + c * d, p.y + s * d, m.height / 2.0, p.theta),
                size: Vec3 { x: *thickness, y: *width, z: m.height },
                bottom_scale: None,
                top_scale: None,
                color: rgba(0.9, 0.6, 0.1, 1.0),
            });
        }
    }
    let mut lines = Vec::with_capacity(f.objects.len());
    for o in &f.objects {
        if let Some(out) = outlines.get(o.id as usize) {
            let h = sc.objects.get(o.id as usize).map_or(0.05, |s| s.height);
            lines.push(line_loop(
                &transform(out, o.pose.x, o.pose.y, o.pose.theta),
                h,
                rgba(0.85, 0.2, 0.2, 1.0),
                0.008,
            ));
        }
    }
    SceneUpdate::of(vec![
        Entity { cylinders, arrows, cubes, ..entity("robots", f.time_s) },
        Entity { lines, ..entity("objects", f.time_s) },
    ])
}

/// A robot's planned path for the object (its current plan), as a line on the floor.
pub fn plan(robot: u32, plan: &[P2], t: f64) -> SceneUpdate {
    let line = Line { kind: 0, ..line_loop(plan, 0.003, rgba(0.95, 0.75, 0.1, 0.9), 0.005) }; // LINE_STRIP
    SceneUpdate::of(vec![Entity { lines: vec![line], ..entity(&format!("plan/{robot}"), t) }])
}

//! Foxglove scene messages (`foxglove.SceneUpdate`, JSON encoding) so a run opens in
//! Foxglove's 3D panel: arena, obstacles, goals, robots and objects.

use mechanics::geometry::transform;
use mechanics::P2;
use protocol::scenario::{Bumper, Scenario};
use protocol::{TaskKind, WorldFrame};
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

fn stamp(t: f64) -> Value {
    let ns = (t * 1e9).round() as u64;
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn pose(x: f64, y: f64, z: f64, theta: f64) -> Value {
    json!({"position": {"x": x, "y": y, "z": z}, "orientation": {"x": 0.0, "y": 0.0, "z": (theta / 2.0).sin(), "w": (theta / 2.0).cos()}})
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

fn line_loop(points: &[P2], z: f64, color: Value, thickness: f64) -> Value {
    json!({
        "type": 1, // LINE_LOOP
        "pose": pose(0.0, 0.0, 0.0, 0.0),
        "thickness": thickness,
        "scale_invariant": false,
        "points": points.iter().map(|p| json!({"x": p[0], "y": p[1], "z": z})).collect::<Vec<_>>(),
        "color": color,
        "colors": [],
        "indices": []
    })
}

fn entity(id: &str, t: f64, body: Value) -> Value {
    let mut e = json!({
        "timestamp": stamp(t), "frame_id": "world", "id": id,
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false, "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [], "triangles": [], "texts": [], "models": []
    });
    if let (Some(e), Some(b)) = (e.as_object_mut(), body.as_object()) {
        for (k, v) in b {
            e.insert(k.clone(), v.clone());
        }
    }
    e
}

/// The static part: arena outline and obstacles.
pub fn static_scene(sc: &Scenario) -> Value {
    let [x0, x1] = sc.arena.x;
    let [y0, y1] = sc.arena.y;
    let mut lines = vec![line_loop(&[[x0, y0], [x1, y0], [x1, y1], [x0, y1]], 0.0, rgba(0.6, 0.6, 0.6, 1.0), 0.01)];
    for o in &sc.obstacles {
        lines.push(line_loop(&o.outline(), 0.05, rgba(0.3, 0.3, 0.3, 1.0), 0.01));
    }
    json!({"deletions": [], "entities": [entity("arena", 0.0, json!({"lines": lines}))]})
}

/// Goals of the task, as rings: robot goals (goto), object targets (swarm; the active
/// one brighter).
pub fn goals(kind: &TaskKind, t: f64) -> Option<Value> {
    let (points, tol, active): (Vec<[f64; 2]>, f64, Option<usize>) = match kind {
        TaskKind::Goto { goals, tolerance_m, .. } => (goals.iter().map(|g| [g.x, g.y]).collect(), *tolerance_m, None),
        TaskKind::Swarm { targets, tolerance_m, active, .. } => (targets.clone(), *tolerance_m, Some(*active)),
        _ => return None,
    };
    let ring = mechanics::shapes::regular_polygon(24, tol);
    let lines: Vec<Value> = points
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let a = if active.is_none_or(|k| k == i) { 1.0 } else { 0.35 };
            line_loop(&transform(&ring, g[0], g[1], 0.0), 0.001, rgba(0.1, 0.7, 0.2, a), 0.006)
        })
        .collect();
    Some(json!({"deletions": [], "entities": [entity("goals", t, json!({"lines": lines}))]}))
}

/// The task density as its 1σ and 2σ ellipses and its centre.
pub fn density(d: &protocol::Density) -> Value {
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
    let spheres = vec![
        json!({"pose": pose(d.mean[0], d.mean[1], 0.01, 0.0), "size": {"x": 0.03, "y": 0.03, "z": 0.03}, "color": rgba(0.6, 0.2, 0.8, 1.0)}),
    ];
    json!({"deletions": [], "entities": [entity("density", d.time_s, json!({"lines": lines, "spheres": spheres}))]})
}

/// Robots and objects of one frame.
pub fn bodies(sc: &Scenario, outlines: &[Vec<P2>], f: &WorldFrame) -> Value {
    let m = &sc.robot_model;
    let mut cylinders = Vec::with_capacity(f.robots.len());
    let mut arrows = Vec::with_capacity(f.robots.len());
    let mut cubes = Vec::new();
    for r in &f.robots {
        let p = r.pose;
        cylinders.push(json!({
            "pose": pose(p.x, p.y, m.height / 2.0, p.theta),
            "size": {"x": 2.0 * m.body_radius, "y": 2.0 * m.body_radius, "z": m.height},
            "bottom_scale": 1.0, "top_scale": 1.0, "color": rgba(0.15, 0.4, 0.9, 0.9)
        }));
        arrows.push(json!({
            "pose": pose(p.x, p.y, m.height + 0.002, p.theta),
            "shaft_length": m.body_radius, "shaft_diameter": 0.006, "head_length": 0.012, "head_diameter": 0.015,
            "color": rgba(1.0, 1.0, 1.0, 1.0)
        }));
        if let Bumper::Flat { width, offset, thickness } = &m.bumper {
            let (s, c) = p.theta.sin_cos();
            let d = offset - thickness / 2.0;
            cubes.push(json!({
                "pose": pose(p.x + c * d, p.y + s * d, m.height / 2.0, p.theta),
                "size": {"x": thickness, "y": width, "z": m.height},
                "color": rgba(0.9, 0.6, 0.1, 1.0)
            }));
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
    json!({"deletions": [], "entities": [
        entity("robots", f.time_s, json!({"cylinders": cylinders, "arrows": arrows, "cubes": cubes})),
        entity("objects", f.time_s, json!({"lines": lines}))
    ]})
}

/// A robot's planned path for the object (its current plan), as a line on the floor.
pub fn plan(robot: u32, plan: &[P2], t: f64) -> Value {
    let mut line = line_loop(plan, 0.003, rgba(0.95, 0.75, 0.1, 0.9), 0.005);
    line["type"] = json!(0); // LINE_STRIP
    json!({"deletions": [], "entities": [entity(&format!("plan/{robot}"), t, json!({"lines": [line]}))]})
}

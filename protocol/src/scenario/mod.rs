//! The scenario file (TOML) and its resolved form.
//!
//! [`load`] parses a file, resolves seeded random placements and checks everything a run
//! needs: every error names the file, the line and the field. The resolved [`Scenario`]
//! is plain JSON-able data; the coordinator serves it to agents on other hosts.

//!
//! The module along its seams: [`schema`] the resolved types, [`raw`] the file's own shape
//! (and its JSON Schema), [`source`] line and field positions, [`resolve`] the checks,
//! [`faults`] the fault injection.

pub mod controller;
pub mod faults;
pub mod raw;
mod resolve;
pub mod schema;
mod source;
pub mod team;
pub mod track;

pub use faults::*;
pub use raw::file_schema;
pub use schema::*;
pub use team::{ForceGains, HeadingSpec, Procedure, TeamSpec, TrajectorySpec};
pub use track::{Piece, TrackSpec};

use mechanics::geometry as geo;
use mechanics::P2;
use source::Ctx;
use std::fmt;
use std::path::Path;

/// A scenario error: where it is and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    pub file: String,
    pub line: Option<usize>,
    pub field: String,
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{}: field `{}`: {}", self.file, l, self.field, self.message),
            None => write!(f, "{}: field `{}`: {}", self.file, self.field, self.message),
        }
    }
}

impl std::error::Error for ScenarioError {}

/// Loads, resolves and checks a scenario file.
pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
    load_with_seed(path, None)
}

/// [`load`], with the file's seed replaced (random placements follow the seed).
pub fn load_with_seed(path: &Path, seed: Option<u64>) -> Result<Scenario, ScenarioError> {
    let file = path.display().to_string();
    let src = std::fs::read_to_string(path).map_err(|e| ScenarioError {
        file: file.clone(),
        line: None,
        field: "(file)".into(),
        message: format!("cannot read: {e}"),
    })?;
    parse_with_seed(&file, &src, seed)
}

/// Parses, resolves and checks scenario text; `file` names it in errors.
pub fn parse(file: &str, src: &str) -> Result<Scenario, ScenarioError> {
    parse_with_seed(file, src, None)
}

/// [`parse`], with the file's seed replaced.
pub fn parse_with_seed(file: &str, src: &str, seed: Option<u64>) -> Result<Scenario, ScenarioError> {
    let cx = Ctx { file, src };
    let mut raw: raw::RawScenario = match toml::from_str(src) {
        Ok(r) => r,
        Err(e) => {
            let span = e.span().map(|s| cx.unknown_key_offset(s.start, e.message()).map_or(s, |o| o..o));
            let field = span.clone().map_or("(file)".into(), |s| cx.key_at(s.start));
            return cx.err(span, field, e.message().trim().to_string());
        }
    };
    if let Some(seed) = seed {
        raw.seed = seed;
    }
    resolve::resolve(&cx, raw)
}

/// An object's outline placed at its initial pose.
pub fn placed_outline(o: &ObjectSpec) -> Vec<P2> {
    geo::transform(&o.shape.outline(), o.pose[0], o.pose[1], o.pose[2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use schema::{MAX_OBSTACLES, MAX_POLYGON_POINTS};

    const GOOD: &str = r#"
name = "t"
seed = 3
[arena]
x = [-1.0, 1.0]
y = [-1.0, 1.0]
[task]
mode = "goto"
[[robots]]
pose = [0.0, 0.0, 0.0]
goal = [0.5, 0.5]
[[robots]]
pose = [0.3, 0.0]
goal = [-0.5, 0.5, 1.0]
"#;

    #[test]
    fn a_good_file_resolves_with_defaults() {
        let s = parse("good.toml", GOOD).unwrap();
        assert_eq!(s.robots.len(), 2);
        assert_eq!(s.robots[1].goal.unwrap().theta, Some(1.0));
        assert_eq!(s.robots[0].goal.unwrap().theta, None);
        assert_eq!(s.robot_model.name, "e-puck");
        assert_eq!(s.time.substeps(), 10);
        // JSON round trip (what agents on other hosts receive).
        let back: Scenario = serde_json::from_slice(&serde_json::to_vec(&s).unwrap()).unwrap();
        assert_eq!(back, s);
    }

    fn err(src: &str) -> ScenarioError {
        parse("bad.toml", src).unwrap_err()
    }

    #[test]
    fn type_errors_name_line_and_field() {
        let e = err(&GOOD.replace("y = [-1.0, 1.0]", "y = \"wide\""));
        assert_eq!(e.line, Some(6), "{e}");
        assert_eq!(e.field, "arena.y", "{e}");
        let e = err(&GOOD.replace("seed = 3", "seed = 3\nspeed = 4"));
        assert!(e.message.contains("unknown field `speed`"), "{e}");
        assert_eq!(e.line, Some(4), "{e}");
        // In the task (serde reports the whole [task] table): the key's own line, and
        // the table's name, not the previous header's, comment and all.
        let src =
            GOOD.replace("[task]", "[task]   # what to do").replace("mode = \"goto\"", "mode = \"goto\"\nspeeed = 4");
        let e = err(&src);
        assert!(e.message.contains("unknown field `speeed`"), "{e}");
        assert_eq!((e.line, e.field.as_str()), (Some(9), "task.speeed"), "{e}");
    }

    #[test]
    fn layout_errors_name_the_item() {
        let e = err(&GOOD.replace("pose = [0.3, 0.0]", "pose = [0.05, 0.0]"));
        assert_eq!(e.field, "robots[1].pose");
        assert!(e.message.contains("overlaps robot 0"), "{e}");
        assert_eq!(e.line, Some(12), "the line of the second [[robots]] entry: {e}");
        let e = err(&GOOD.replace("goal = [0.5, 0.5]", "goal = [1.5, 0.5]"));
        assert_eq!(e.field, "robots[0].goal");
        assert!(e.message.contains("outside the arena"), "{e}");
        let obstacle = "[[obstacles]]\nkind = \"circle\"\ncenter = [0.3, 0.05]\nradius = 0.1\n";
        let e = err(&format!("{GOOD}{obstacle}"));
        assert!(e.message.contains("inside obstacle 0"), "{e}");
        let object = "[[objects]]\nshape = { kind = \"rectangle\", width = 0.2, height = 0.2 }\npose = [0.0, 0.05, 0.0]\nmass = 0.5\nfloor_friction = 0.5\n";
        let e = err(&format!("{GOOD}{object}"));
        assert!(e.message.contains("inside object 0"), "{e}");
    }

    #[test]
    fn zero_robots_and_missing_goals_are_errors() {
        let none: String = GOOD.split("[[robots]]").next().unwrap().to_string();
        let e = err(&none);
        assert_eq!(e.field, "robots");
        let e = err(&GOOD.replace("goal = [0.5, 0.5]\n", ""));
        assert_eq!(e.field, "robots[0].goal");
    }

    #[test]
    fn swarm_placement_is_seeded_and_clear() {
        let src = GOOD
            .replace("mode = \"goto\"", "mode = \"goto\"\n[swarm]\ncount = 12\nregion = [-0.9, 0.9, -0.9, 0.9]")
            .replace("[[robots]]", "[[nothing]]");
        // A swarm without goals fails in goto mode: the error names the swarm's robots.
        let src = src.split("[[nothing]]").next().unwrap().to_string();
        let e = err(&src);
        assert_eq!(e.field, "robots[0].goal");
        let too_many = src.replace("count = 12", "count = 5000");
        assert_eq!(err(&too_many).field, "swarm.count");
    }

    /// Every list is bounded, with the field and the line of the entry past the bound.
    #[test]
    fn lists_are_bounded_with_named_errors() {
        let circle = |i: usize| {
            format!("[[obstacles]]\nkind = \"circle\"\ncenter = [{}, 0.9]\nradius = 0.001\n", -0.99 + 0.0035 * i as f64)
        };
        let many: String = (0..=MAX_OBSTACLES).map(circle).collect();
        let e = err(&format!("{GOOD}{many}"));
        assert_eq!(e.field, format!("obstacles[{MAX_OBSTACLES}]"), "{e}");
        assert!(e.line.is_some() && e.message.contains("at most 500 obstacles"), "{e}");
        let points: Vec<String> = (0..=MAX_POLYGON_POINTS)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / (MAX_POLYGON_POINTS + 1) as f64;
                format!("[{:.4}, {:.4}]", 0.8 + 0.1 * a.cos(), 0.8 + 0.1 * a.sin())
            })
            .collect();
        let poly = format!("[[obstacles]]\nkind = \"polygon\"\npoints = [{}]\n", points.join(", "));
        let e = err(&format!("{GOOD}{poly}"));
        assert_eq!(e.field, "obstacles[0].points", "{e}");
        assert!(e.message.contains("at most 256 entries, got 257"), "{e}");
    }

    #[test]
    fn missing_file_is_a_clear_error() {
        let e = load(Path::new("/nonexistent/x.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/x.toml"));
        assert!(e.message.contains("cannot read"));
    }
}

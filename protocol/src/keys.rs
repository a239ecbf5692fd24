//! Key expressions: everything of a run lives under `pushswarm/<run>/`, so concurrent
//! runs share a router without seeing each other.

/// Builds the keys of one run, and holds its key ([`crate::auth`]) if it has one.
#[derive(Debug, Clone)]
pub struct Keys {
    root: String,
    secret: Option<std::sync::Arc<RunKey>>,
}

impl Keys {
    /// `run` must be a single key chunk: no `/`, `*`, `$`, `?` or `#`.
    pub fn new(run: &str) -> Result<Self, String> {
        if run.is_empty() || run.contains(['/', '*', '$', '?', '#']) {
            return Err(format!("run name {run:?} is not a single key chunk"));
        }
        Ok(Self { root: format!("pushswarm/{run}"), secret: None })
    }

    /// These keys with the run's key: messages are tagged and checked with it.
    pub fn with_secret(mut self, secret: Option<RunKey>) -> Self {
        self.secret = secret.map(std::sync::Arc::new);
        self
    }

    /// Whether the run has a key.
    pub fn keyed(&self) -> bool {
        self.secret.is_some()
    }

    /// The tag of `payload` on `key` when the run has a key.
    pub fn tag(&self, key: &str, payload: &[u8]) -> Option<[u8; crate::auth::TAG_LEN]> {
        self.secret.as_ref().map(|k| k.tag(key, payload))
    }

    /// Whether a message on `key` may be acted on: always in a run without a key; in a
    /// keyed run only when `tag` is the payload's.
    pub fn authentic(&self, key: &str, payload: &[u8], tag: Option<&[u8]>) -> bool {
        match &self.secret {
            None => true,
            Some(k) => tag.is_some_and(|t| k.verify(key, payload, t)),
        }
    }
    pub fn root(&self) -> &str {
        &self.root
    }
    /// The run's name, as given to [`Keys::new`].
    pub fn run(&self) -> &str {
        &self.root["pushswarm/".len()..]
    }
    /// Every key of the run.
    pub fn all(&self) -> String {
        format!("{}/**", self.root)
    }
    pub fn frame(&self) -> String {
        format!("{}/frame", self.root)
    }
    pub fn task(&self) -> String {
        format!("{}/task", self.root)
    }
    pub fn density(&self) -> String {
        format!("{}/density", self.root)
    }
    pub fn tick(&self) -> String {
        format!("{}/tick", self.root)
    }
    pub fn targets(&self) -> String {
        format!("{}/targets", self.root)
    }
    pub fn sim_stats(&self) -> String {
        format!("{}/sim_stats", self.root)
    }
    pub fn summary(&self) -> String {
        format!("{}/summary", self.root)
    }
    /// Queryable that serves the scenario (as JSON) to agents on other hosts.
    pub fn scenario(&self) -> String {
        format!("{}/scenario", self.root)
    }
    /// Queryable that serves the task in force and the newest density ([`crate::TaskState`]).
    pub fn state(&self) -> String {
        format!("{}/state", self.root)
    }
    /// A team task's assignment of `robot` ([`crate::Assignment`]).
    pub fn assign(&self, robot: u32) -> String {
        format!("{}/assign/{robot}", self.root)
    }
    pub fn cmd(&self, robot: u32) -> String {
        format!("{}/robot/{robot}/cmd", self.root)
    }
    pub fn all_cmds(&self) -> String {
        format!("{}/robot/*/cmd", self.root)
    }
    pub fn status(&self, robot: u32) -> String {
        format!("{}/robot/{robot}/status", self.root)
    }
    pub fn all_statuses(&self) -> String {
        format!("{}/robot/*/status", self.root)
    }
    pub fn alive(&self, role: &str, id: &str) -> String {
        format!("{}/alive/{role}/{id}", self.root)
    }
    pub fn all_alive(&self) -> String {
        format!("{}/alive/**", self.root)
    }
    /// Parses `pushswarm/<run>/alive/<role>/<id>` into `(role, id)`.
    pub fn parse_alive<'a>(&self, key: &'a str) -> Option<(&'a str, &'a str)> {
        let rest = key.strip_prefix(self.root.as_str())?.strip_prefix("/alive/")?;
        rest.split_once('/')
    }
    /// Parses `pushswarm/<run>/robot/<id>/<leaf>` into `(id, leaf)`.
    pub fn parse_robot<'a>(&self, key: &'a str) -> Option<(u32, &'a str)> {
        let rest = key.strip_prefix(self.root.as_str())?.strip_prefix("/robot/")?;
        let (id, leaf) = rest.split_once('/')?;
        Some((id.parse().ok()?, leaf))
    }
}

/// The largest payload a run's frame carries for `bodies` robots and objects, bytes: a
/// body's state is under 300 bytes of JSON; four times that, and room for the rest.
pub fn frame_bound(bodies: usize) -> usize {
    16 * 1024 + 1200 * bodies
}

/// The largest payload, bytes, a message on each kind of a run's keys may carry, as
/// `(key expression under pushswarm/<run>/, bytes)`: the bounds of the scenario's lists
/// ([`crate::scenario::schema`]) with room to spare. The router drops larger messages
/// (its low-pass filter) and every role drops them undecoded ([`max_payload`]), so a
/// stranger's large messages reach no role. The frame's bound is the largest scenario's
/// ([`frame_bound`]); a run's router applies its own scenario's to frames and to the
/// simulator's report.
pub const PAYLOAD_LIMITS: [(&str, usize); 12] = [
    ("frame", 16 * 1024 + 1200 * 1100),
    // The simulator's report at the end: every body's final pose, as a frame.
    ("sim_stats", 16 * 1024 + 1200 * 1100),
    // A swarm task lists its (at most 500) targets.
    ("task", 64 * 1024),
    ("density", 16 * 1024),
    ("tick", 4 * 1024),
    // A target result per target, the metrics, the agents' events.
    ("summary", 128 * 1024),
    ("targets", 64 * 1024),
    ("assign/*", 16 * 1024),
    ("robot/*/cmd", 4 * 1024),
    // A status carries the robot's plan when it changes.
    ("robot/*/status", 128 * 1024),
    // The scenario served to the roles (polygons of up to 256 points).
    ("scenario", 8 * 1024 * 1024),
    ("state", 512 * 1024),
];

/// The largest payload a message on `key` may carry ([`PAYLOAD_LIMITS`]); 64 KiB for a
/// key of no known kind.
pub fn max_payload(key: &str) -> usize {
    let leaf = key.strip_prefix("pushswarm/").and_then(|k| k.split_once('/')).map_or(key, |(_, rest)| rest);
    let robot = leaf.strip_prefix("robot/").and_then(|r| r.split_once('/')).map(|(_, l)| l);
    let kind = match (robot, leaf.split_once('/')) {
        (Some("cmd"), _) => "robot/*/cmd",
        (Some("status"), _) => "robot/*/status",
        (_, Some(("assign", _))) => "assign/*",
        _ => leaf,
    };
    PAYLOAD_LIMITS.iter().find(|(k, _)| *k == kind).map_or(64 * 1024, |(_, n)| *n)
}

use crate::auth::RunKey;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_has_its_bound() {
        let k = Keys::new("r1").unwrap();
        assert_eq!(max_payload(&k.cmd(3)), 4 * 1024);
        assert_eq!(max_payload(&k.status(12)), 128 * 1024);
        assert_eq!(max_payload(&k.assign(2)), 16 * 1024);
        assert_eq!(max_payload(&k.tick()), 4 * 1024);
        assert!(max_payload(&k.frame()) >= frame_bound(1100));
        assert_eq!(max_payload("pushswarm/r1/whatever"), 64 * 1024);
    }

    #[test]
    fn keys_and_parsing() {
        let k = Keys::new("r1").unwrap();
        assert_eq!(k.cmd(3), "pushswarm/r1/robot/3/cmd");
        assert_eq!(k.run(), "r1");
        assert_eq!(k.parse_robot(&k.cmd(12)), Some((12, "cmd")));
        assert_eq!(k.parse_alive(&k.alive("agent", "7")), Some(("agent", "7")));
        assert_eq!(k.parse_robot("pushswarm/other/robot/1/cmd"), None);
        assert!(Keys::new("a/b").is_err());
        assert!(Keys::new("").is_err());
    }
}

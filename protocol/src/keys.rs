//! Key expressions: everything of a run lives under `pushswarm/<run>/`, so concurrent
//! runs share a router without seeing each other.

/// Builds the keys of one run.
#[derive(Debug, Clone)]
pub struct Keys {
    root: String,
}

impl Keys {
    /// `run` must be a single key chunk: no `/`, `*`, `$`, `?` or `#`.
    pub fn new(run: &str) -> Result<Self, String> {
        if run.is_empty() || run.contains(['/', '*', '$', '?', '#']) {
            return Err(format!("run name {run:?} is not a single key chunk"));
        }
        Ok(Self { root: format!("pushswarm/{run}") })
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

#[cfg(test)]
mod tests {
    use super::*;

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

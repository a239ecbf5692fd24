//! Source positions: byte offsets of the TOML file turned into the line and the dotted
//! field name that every scenario error carries.

use super::ScenarioError;

pub(super) struct Ctx<'a> {
    pub file: &'a str,
    pub src: &'a str,
}

impl Ctx<'_> {
    pub fn line(&self, offset: usize) -> usize {
        self.src[..offset.min(self.src.len())].bytes().filter(|&b| b == b'\n').count() + 1
    }
    pub fn err<T>(
        &self,
        span: Option<std::ops::Range<usize>>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Result<T, ScenarioError> {
        Err(ScenarioError {
            file: self.file.to_string(),
            line: span.map(|s| self.line(s.start)),
            field: field.into(),
            message: message.into(),
        })
    }
    /// Where serde reports "unknown field `x`" against a whole table (it does for the
    /// `mode`-tagged task), the start of the line in that table that sets `x`.
    pub fn unknown_key_offset(&self, span_start: usize, message: &str) -> Option<usize> {
        let name = message.split("unknown field `").nth(1)?.split('`').next()?;
        let mut offset = self.src[..span_start.min(self.src.len())].rfind('\n').map_or(0, |i| i + 1);
        for (k, line) in self.src[offset..].split_inclusive('\n').enumerate() {
            let t = line.trim();
            if k > 0 && t.starts_with('[') {
                return None;
            }
            if t.contains('=') && t.split('=').next().map(str::trim) == Some(name) {
                return Some(offset);
            }
            offset += line.len();
        }
        None
    }
    /// The dotted key of the line at `offset`: the nearest `[table]` header and the key.
    pub fn key_at(&self, offset: usize) -> String {
        let before = &self.src[..offset.min(self.src.len())];
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let line = self.src[line_start..].lines().next().unwrap_or("");
        let header = |l: &str| {
            let l = l.split('#').next().unwrap_or("").trim();
            l.starts_with('[').then(|| l.trim_matches(|c| c == '[' || c == ']').trim().to_string())
        };
        if let Some(t) = header(line) {
            return t; // the error is about this table as a whole
        }
        let key = line.split('=').next().unwrap_or("").trim().to_string();
        let table = before[..line_start].lines().rev().find_map(header);
        match (table, key.is_empty()) {
            (Some(t), false) => format!("{t}.{key}"),
            (Some(t), true) => t,
            (None, false) => key,
            (None, true) => "(top level)".into(),
        }
    }
}

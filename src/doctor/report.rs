//! The doctor's verdicts: one [`Check`] per fact looked at (pass, warn, fail or skip, with
//! what was found and the exact command that fixes it), and their text and JSON forms.

use serde::{Deserialize, Serialize};

/// The verdict of one check.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// As a run needs it.
    Pass,
    /// A run works, but not as well as it could (timing, recovery): the fix says how.
    Warn,
    /// A run would fail or be unsafe to start: the fix says how.
    Fail,
    /// Not applicable or not measurable here; the detail says why.
    Skip,
}

impl Status {
    /// `pass`, `warn`, `fail`, `skip`.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Pass => "pass",
            Self::Warn => "warn",
            Self::Fail => "fail",
            Self::Skip => "skip",
        }
    }
}

/// One check: what was looked at, the verdict, what was found, and the fix (empty when
/// there is nothing to fix).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Check {
    pub name: String,
    pub status: Status,
    pub detail: String,
    pub fix: String,
}

impl Check {
    fn new(name: &str, status: Status, detail: String, fix: &str) -> Check {
        Check {
            name: name.to_string(),
            status,
            detail,
            fix: fix.to_string(),
        }
    }

    /// A passed check (no fix).
    #[must_use]
    pub fn pass(name: &str, detail: impl Into<String>) -> Check {
        Check::new(name, Status::Pass, detail.into(), "")
    }

    /// A warning with its fix.
    #[must_use]
    pub fn warn(name: &str, detail: impl Into<String>, fix: impl AsRef<str>) -> Check {
        Check::new(name, Status::Warn, detail.into(), fix.as_ref())
    }

    /// A failure with its fix.
    #[must_use]
    pub fn fail(name: &str, detail: impl Into<String>, fix: impl AsRef<str>) -> Check {
        Check::new(name, Status::Fail, detail.into(), fix.as_ref())
    }

    /// A skipped check: the detail says why, the fix what would make it measurable.
    #[must_use]
    pub fn skip(name: &str, detail: impl Into<String>, fix: impl AsRef<str>) -> Check {
        Check::new(name, Status::Skip, detail.into(), fix.as_ref())
    }
}

/// Every check of one `hilgate doctor`, in the order made: what `--json` prints.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Report {
    pub checks: Vec<Check>,
}

impl Report {
    /// Whether any check failed (the exit status is then 1).
    #[must_use]
    pub fn failed(&self) -> bool {
        self.checks.iter().any(|c| c.status == Status::Fail)
    }

    /// How many checks have `status`.
    #[must_use]
    pub fn count(&self, status: Status) -> usize {
        self.checks.iter().filter(|c| c.status == status).count()
    }

    /// `{"checks": [{"name", "status", "detail", "fix"}, ...]}`.
    #[must_use]
    pub fn json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// One line per check (`fail  can0 bitrate: ...`), the fix indented under it, and a total.
    #[must_use]
    pub fn text(&self) -> String {
        let mut out = String::new();
        for c in &self.checks {
            out.push_str(&format!(
                "{:<4}  {}: {}\n",
                c.status.as_str(),
                c.name,
                c.detail
            ));
            if !c.fix.is_empty() {
                out.push_str(&format!("      fix: {}\n", c.fix));
            }
        }
        out.push_str(&format!(
            "{} checks: {} pass, {} warn, {} fail, {} skip\n",
            self.checks.len(),
            self.count(Status::Pass),
            self.count(Status::Warn),
            self.count(Status::Fail),
            self.count(Status::Skip)
        ));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_json_has_exactly_the_four_fields_per_check() {
        let r = Report {
            checks: vec![Check::pass("a", "fine"), Check::fail("b", "broken", "do x")],
        };
        let v: serde_json::Value = serde_json::from_str(&r.json()).unwrap();
        let obj = v.as_object().unwrap();
        assert_eq!(obj.keys().collect::<Vec<_>>(), ["checks"]);
        let checks = v["checks"].as_array().unwrap();
        assert_eq!(checks.len(), 2);
        for c in checks {
            let mut keys: Vec<&String> = c.as_object().unwrap().keys().collect();
            keys.sort();
            assert_eq!(keys, ["detail", "fix", "name", "status"]);
        }
        assert_eq!(checks[1]["status"], "fail");
        assert!(r.failed());
        assert!(
            r.text().contains("fail  b: broken\n      fix: do x\n"),
            "{}",
            r.text()
        );
    }
}

//! The paper's own Table 1 (section 5), print errors corrected: `data/paper-table1.csv`,
//! whose header comment lists every correction (and docs/campaign.md explains them).

use serde::Serialize;

use super::stats::{Maxima, PoseError, PoseMm};

/// The corrected table, embedded.
pub const PAPER_TABLE1_CSV: &str = include_str!("../../data/paper-table1.csv");

/// The maxima the paper states in its text (bio-inspired SMC): 1.2 mm in the YZ plane,
/// 0.78 deg in beta.
pub const PAPER_STATED_MAX_YZ_MM: f64 = 1.2;
pub const PAPER_STATED_MAX_BETA_DEG: f64 = 0.78;

/// One row of the paper's table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperRow {
    pub point: String,
    pub desired: PoseMm,
    /// Conventional SMC (`y'`, `z'`, `beta'`); `None` where the table has no value (P13).
    pub smc: Option<PoseMm>,
    /// Bio-inspired SMC.
    pub bio: Option<PoseMm>,
    /// What was corrected in this row (empty: printed as is).
    pub correction: String,
}

impl PaperRow {
    /// The row's values for controller `name` (`smc` or `bio`; the paper has no others).
    #[must_use]
    pub fn of(&self, name: &str) -> Option<PoseMm> {
        match name {
            "smc" => self.smc,
            "bio" => self.bio,
            _ => None,
        }
    }

    /// Measured minus desired for controller `name`.
    #[must_use]
    pub fn error(&self, name: &str) -> Option<PoseError> {
        self.of(name).map(|m| PoseError::between(&m, &self.desired))
    }
}

/// The paper's table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperTable {
    pub rows: Vec<PaperRow>,
}

/// A malformed line of the paper's CSV.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("data/paper-table1.csv line {line}: {message}")]
pub struct PaperError {
    pub line: usize,
    pub message: String,
}

fn cell(v: &str, line: usize, what: &str) -> Result<Option<f64>, PaperError> {
    if v.trim().is_empty() {
        return Ok(None);
    }
    v.trim().parse().map(Some).map_err(|_| PaperError {
        line,
        message: format!("{what} `{v}` is not a number"),
    })
}

fn pose(c: &[&str], at: usize, line: usize) -> Result<Option<PoseMm>, PaperError> {
    let v = [
        cell(c[at], line, "y")?,
        cell(c[at + 1], line, "z")?,
        cell(c[at + 2], line, "beta")?,
    ];
    match v {
        [Some(y), Some(z), Some(b)] => Ok(Some(PoseMm {
            y_mm: y,
            z_mm: z,
            beta_deg: b,
        })),
        [None, None, None] => Ok(None),
        _ => Err(PaperError {
            line,
            message: "a pose with some cells empty".to_string(),
        }),
    }
}

impl PaperTable {
    /// Parses the CSV (`#` lines are comments; a header row; 11 columns).
    ///
    /// # Errors
    /// [`PaperError`] naming the line.
    pub fn parse(text: &str) -> Result<Self, PaperError> {
        let mut rows = Vec::new();
        let mut header = false;
        for (i, l) in text.lines().enumerate() {
            let line = i + 1;
            if l.starts_with('#') || l.trim().is_empty() {
                continue;
            }
            if !header {
                header = true;
                continue;
            }
            let c: Vec<&str> = l.splitn(11, ',').collect();
            if c.len() != 11 {
                return Err(PaperError {
                    line,
                    message: format!("{} columns, expected 11", c.len()),
                });
            }
            let desired = pose(&c, 1, line)?.ok_or(PaperError {
                line,
                message: "no desired pose".to_string(),
            })?;
            rows.push(PaperRow {
                point: c[0].to_string(),
                desired,
                smc: pose(&c, 4, line)?,
                bio: pose(&c, 7, line)?,
                correction: c[10].trim().to_string(),
            });
        }
        Ok(Self { rows })
    }

    /// The embedded table.
    ///
    /// # Errors
    /// [`PaperError`] if the embedded file is malformed (a unit test guards it).
    pub fn embedded() -> Result<Self, PaperError> {
        Self::parse(PAPER_TABLE1_CSV)
    }

    /// The row of point `name` (`P1` ..).
    #[must_use]
    pub fn row(&self, name: &str) -> Option<&PaperRow> {
        self.rows.iter().find(|r| r.point == name)
    }

    /// The maxima of controller `name`'s errors over the rows that have values.
    #[must_use]
    pub fn maxima(&self, name: &str) -> Option<Maxima> {
        Maxima::of(
            self.rows
                .iter()
                .filter_map(|r| Some((r.point.as_str(), r.error(name)?))),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::TABLE1_POINTS_MM;

    #[test]
    fn the_embedded_table_has_the_thirteen_points_of_the_path() {
        let t = PaperTable::embedded().unwrap();
        assert_eq!(t.rows.len(), 13);
        for (i, (r, [y, z])) in t.rows.iter().zip(TABLE1_POINTS_MM).enumerate() {
            assert_eq!(r.point, format!("P{}", i + 1));
            assert_eq!(
                (r.desired.y_mm, r.desired.z_mm, r.desired.beta_deg),
                (y, z, 0.0)
            );
        }
        assert!(t.row("P13").unwrap().smc.is_none());
        assert!(t.row("P12").unwrap().bio.is_some());
        assert!(t.row("P4").unwrap().correction.contains("-15.12"));
    }

    #[test]
    fn corrected_values_sit_near_their_points() {
        // Every corrected measurement is within 2 mm and 1 deg of its desired pose.
        let t = PaperTable::embedded().unwrap();
        for r in &t.rows {
            for c in ["smc", "bio"] {
                if let Some(e) = r.error(c) {
                    assert!(
                        e.yz_mm < 2.0 && e.beta_deg.abs() < 1.0,
                        "{} {c}: {e:?}",
                        r.point
                    );
                }
            }
        }
    }

    #[test]
    fn the_bio_maxima_are_the_ones_the_paper_states() {
        let t = PaperTable::embedded().unwrap();
        let m = t.maxima("bio").unwrap();
        assert!((m.yz_mm - PAPER_STATED_MAX_YZ_MM).abs() < 0.05, "{m:?}");
        assert_eq!(m.yz_point, "P1");
        assert!((m.beta_deg - PAPER_STATED_MAX_BETA_DEG).abs() < 1e-12);
        assert_eq!(m.beta_point, "P8");
        assert!(t.maxima("smc").unwrap().yz_mm > m.yz_mm);
        assert!(t.maxima("pd").is_none());
    }

    #[test]
    fn malformed_lines_are_named() {
        let e = PaperTable::parse("h\nP1,1,2,0,x,1,1,,,,\n").unwrap_err();
        assert_eq!(e.line, 2);
        let e = PaperTable::parse("h\nP1,1,2\n").unwrap_err();
        assert!(e.message.contains("3 columns"));
        let e = PaperTable::parse("h\nP1,1,2,0,1,,1,,,,\n").unwrap_err();
        assert!(e.message.contains("some cells empty"));
    }
}

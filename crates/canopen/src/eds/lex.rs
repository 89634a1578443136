//! The INI layer of an EDS (CiA 306 4.3): sections, `Key=Value` lines, comments.

use super::{EdsEntry, EdsError, EdsErrorKind, EdsSection};

pub(super) fn lex(text: &str) -> Result<Vec<EdsSection>, EdsError> {
    let mut sections: Vec<EdsSection> = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let t = raw.trim_start_matches('\u{feff}').trim();
        if t.is_empty() || t.starts_with(';') {
            continue;
        }
        if let Some(rest) = t.strip_prefix('[') {
            let Some(name) = rest.strip_suffix(']') else {
                return Err(EdsError {
                    line,
                    section: None,
                    key: None,
                    kind: EdsErrorKind::Syntax { text: t.to_owned() },
                });
            };
            let name = name.trim();
            if let Some(first) = sections.iter().find(|s| s.name.eq_ignore_ascii_case(name)) {
                return Err(EdsError {
                    line,
                    section: Some(name.to_owned()),
                    key: None,
                    kind: EdsErrorKind::DuplicateSection {
                        first_line: first.line,
                    },
                });
            }
            sections.push(EdsSection {
                name: name.to_owned(),
                line,
                entries: Vec::new(),
            });
            continue;
        }
        let Some((key, value)) = t.split_once('=') else {
            return Err(EdsError {
                line,
                section: sections.last().map(|s| s.name.clone()),
                key: None,
                kind: EdsErrorKind::Syntax { text: t.to_owned() },
            });
        };
        let key = key.trim();
        let Some(section) = sections.last_mut() else {
            return Err(EdsError {
                line,
                section: None,
                key: Some(key.to_owned()),
                kind: EdsErrorKind::KeyOutsideSection,
            });
        };
        if key.is_empty() {
            return Err(EdsError {
                line,
                section: Some(section.name.clone()),
                key: None,
                kind: EdsErrorKind::Syntax { text: t.to_owned() },
            });
        }
        if let Some(first) = section.entry(key) {
            return Err(EdsError {
                line,
                section: Some(section.name.clone()),
                key: Some(key.to_owned()),
                kind: EdsErrorKind::DuplicateKey {
                    first_line: first.line,
                },
            });
        }
        section.entries.push(EdsEntry {
            key: key.to_owned(),
            value: value.trim().to_owned(),
            line,
        });
    }
    Ok(sections)
}

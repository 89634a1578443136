//! docs/architecture.md's module table says, per module of the root crate, which other modules
//! it uses. This checks every row against the sources: the modules a file names as
//! `crate::<module>` (in code or in doc links) are exactly the ones the table lists.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The top-level modules of the root crate (`pub mod` in src/lib.rs).
fn top_modules() -> BTreeSet<String> {
    let lib = std::fs::read_to_string(Path::new(ROOT).join("src/lib.rs")).unwrap();
    lib.lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .map(|m| m.trim_end_matches(';').to_string())
        .collect()
}

/// The Rust files of `module` (`harness::lockstep` is src/harness/lockstep.rs; `gateway` is
/// src/gateway/ or src/gateway.rs).
fn files_of(module: &str) -> Vec<PathBuf> {
    let rel = module.replace("::", "/");
    let dir = Path::new(ROOT).join("src").join(&rel);
    let file = Path::new(ROOT).join("src").join(format!("{rel}.rs"));
    let mut out = Vec::new();
    if file.is_file() {
        out.push(file);
    }
    let mut stack = vec![dir];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    assert!(!out.is_empty(), "no source for module {module}");
    out
}

/// The other top-level modules that the files of `module` name as `crate::<name>`.
fn used_by(module: &str, top: &BTreeSet<String>) -> BTreeSet<String> {
    let own = module.split("::").next().unwrap();
    let mut used = BTreeSet::new();
    for f in files_of(module) {
        let text = std::fs::read_to_string(&f).unwrap();
        for (i, _) in text.match_indices("crate::") {
            // `hilgate_config::` and the like end in "crate::" too only as part of a word.
            if text[..i].ends_with(|c: char| c.is_alphanumeric() || c == '_') {
                continue;
            }
            let name: String = text[i + "crate::".len()..]
                .chars()
                .take_while(|c| c.is_ascii_lowercase() || *c == '_')
                .collect();
            if name != own && top.contains(&name) {
                used.insert(name);
            }
        }
    }
    used
}

/// The rows of the table: module and the modules in its "uses" column.
fn table() -> Vec<(String, BTreeSet<String>)> {
    let doc = std::fs::read_to_string(Path::new(ROOT).join("docs/architecture.md")).unwrap();
    let mut rows = Vec::new();
    for line in doc.lines() {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        // "| `module` | what | uses |" splits into ["", module, what, uses, ""].
        if cells.len() != 5 || !cells[1].starts_with('`') {
            continue;
        }
        let module = cells[1].trim_matches('`').to_string();
        let uses = cells[3]
            .split(',')
            .filter_map(|u| u.trim().strip_prefix('`'))
            .filter_map(|u| u.split('`').next())
            .map(str::to_string)
            .collect();
        rows.push((module, uses));
    }
    rows
}

#[test]
fn every_uses_claim_of_the_architecture_table_matches_the_sources() {
    let top = top_modules();
    let rows = table();
    assert!(rows.len() >= top.len(), "table rows: {rows:?}");
    let mut wrong = Vec::new();
    for (module, claimed) in &rows {
        let actual = used_by(module, &top);
        if &actual != claimed {
            wrong.push(format!(
                "{module}: the table says {claimed:?}, the sources use {actual:?}"
            ));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn every_module_of_the_crate_has_a_row() {
    let rows: BTreeSet<String> = table()
        .into_iter()
        .map(|(m, _)| m.split("::").next().unwrap().to_string())
        .collect();
    let missing: Vec<_> = top_modules().difference(&rows).cloned().collect();
    assert!(missing.is_empty(), "no row for {missing:?}");
}

#[test]
fn nothing_in_the_gateway_names_run_or_control() {
    let used = used_by("gateway", &top_modules());
    assert!(
        !used.contains("run") && !used.contains("control"),
        "{used:?}"
    );
}

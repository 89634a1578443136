//! Every dependency claim of docs/architecture.md ("Layers"), checked on the sources: the
//! workspace crate graph from the Cargo.toml files, the root crate's module layers from the
//! `crate::` paths under `src/<module>/`, and the protocol core's independence from IO.
//!
//! The allowed edges are written once, here; the doc and `src/lib.rs` say the same in words.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The workspace crates and the workspace crates each may depend on (normal dependencies).
const CRATE_EDGES: &[(&str, &[&str])] = &[
    ("hilgate-mechanism", &[]),
    ("hilgate-canopen", &[]),
    ("hilgate-canbus", &["hilgate-canopen"]),
    ("hilgate-config", &["hilgate-mechanism", "hilgate-canopen"]),
    ("hilgate-runlog", &["hilgate-canopen"]),
    (
        "hil-sim",
        &[
            "hilgate-mechanism",
            "hilgate-config",
            "hilgate-canopen",
            "hilgate-canbus",
        ],
    ),
    (
        "hilgate",
        &[
            "hilgate-mechanism",
            "hilgate-canopen",
            "hilgate-canbus",
            "hilgate-config",
            "hil-sim",
            "hilgate-runlog",
        ],
    ),
];

/// The dev-only crate: a dev-dependency of test binaries, never a normal dependency.
const DEV_ONLY: &str = "hilgate-testkit";

/// The root crate's modules by layer: a module may use modules of lower layers only.
const MODULE_LAYERS: &[(&str, u8)] = &[
    ("trajectory", 0),
    ("commission", 0),
    ("scene", 0),
    ("diag", 0),
    ("supervisor", 0),
    ("gateway", 1),
    ("doctor", 1),
    ("control", 2),
    ("harness", 2),
    ("run", 3),
    ("campaign", 4),
    ("report", 4),
    ("bench", 4),
    ("live", 4),
    ("replay", 5),
    ("soak", 5),
    ("cli", 6),
];

/// What the sans-IO core may depend on at all (no socket, thread, clock or runtime crate).
const CANOPEN_DEPENDENCIES: &[&str] = &["thiserror", "heapless"];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read_toml(path: &Path) -> toml::Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.parse()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A workspace member: its package name, its manifest, its normal and dev dependencies as
/// package names (a `workspace = true` key resolved through `[workspace.dependencies]`).
#[derive(Debug)]
struct Member {
    name: String,
    manifest: toml::Table,
    normal: BTreeSet<String>,
    dev: BTreeSet<String>,
}

fn members() -> Vec<Member> {
    let top = read_toml(&root().join("Cargo.toml"));
    let workspace = top["workspace"].as_table().expect("[workspace]");
    let shared = workspace["dependencies"]
        .as_table()
        .expect("[workspace.dependencies]");
    let package_of = |key: &str, spec: &toml::Value| -> String {
        let spec = match spec.get("workspace").and_then(toml::Value::as_bool) {
            Some(true) => shared
                .get(key)
                .unwrap_or_else(|| panic!("{key} not shared")),
            _ => spec,
        };
        spec.get("package")
            .and_then(toml::Value::as_str)
            .unwrap_or(key)
            .to_owned()
    };
    let deps = |manifest: &toml::Table, section: &str| -> BTreeSet<String> {
        manifest
            .get(section)
            .and_then(toml::Value::as_table)
            .map(|t| t.iter().map(|(k, v)| package_of(k, v)).collect())
            .unwrap_or_default()
    };
    workspace["members"]
        .as_array()
        .expect("members")
        .iter()
        .map(|m| {
            let dir = root().join(m.as_str().expect("member path"));
            let manifest = read_toml(&dir.join("Cargo.toml"));
            Member {
                name: manifest["package"]["name"]
                    .as_str()
                    .expect("package.name")
                    .to_owned(),
                normal: deps(&manifest, "dependencies"),
                dev: deps(&manifest, "dev-dependencies"),
                manifest,
            }
        })
        .collect()
}

#[test]
fn workspace_crates_point_only_down() {
    let members = members();
    let names: BTreeSet<&str> = members.iter().map(|m| m.name.as_str()).collect();
    let allowed: BTreeMap<&str, &[&str]> = CRATE_EDGES.iter().copied().collect();
    let mut wrong = Vec::new();
    for m in &members {
        if m.name == DEV_ONLY {
            continue;
        }
        let Some(ok) = allowed.get(m.name.as_str()) else {
            wrong.push(format!("{} is not in CRATE_EDGES (and the doc)", m.name));
            continue;
        };
        for d in m.normal.iter().filter(|d| names.contains(d.as_str())) {
            if !ok.contains(&d.as_str()) {
                wrong.push(format!("{} -> {d}", m.name));
            }
        }
    }
    for (name, _) in CRATE_EDGES {
        assert!(names.contains(name), "{name} is no workspace member");
    }
    assert!(
        wrong.is_empty(),
        "crate edges the doc does not allow: {wrong:?}"
    );
}

#[test]
fn the_testkit_is_a_dev_only_unpublished_crate() {
    let members = members();
    let kit = members
        .iter()
        .find(|m| m.name == DEV_ONLY)
        .expect("crates/testkit is a workspace member");
    assert_eq!(
        kit.manifest["package"]
            .get("publish")
            .and_then(toml::Value::as_bool),
        Some(false),
        "{DEV_ONLY} has publish = false"
    );
    let users: Vec<_> = members
        .iter()
        .filter(|m| m.dev.contains(DEV_ONLY))
        .map(|m| m.name.as_str())
        .collect();
    assert!(
        users.len() >= 4,
        "the no-alloc tests of four crates use it: {users:?}"
    );
    for m in &members {
        assert!(
            !m.normal.contains(DEV_ONLY),
            "{} depends on {DEV_ONLY}",
            m.name
        );
    }
}

#[test]
fn the_protocol_core_has_no_io_dependency() {
    let members = members();
    let canopen = members
        .iter()
        .find(|m| m.name == "hilgate-canopen")
        .unwrap();
    let extra: Vec<_> = canopen
        .normal
        .iter()
        .filter(|d| !CANOPEN_DEPENDENCIES.contains(&d.as_str()))
        .collect();
    assert!(extra.is_empty(), "canopen depends on {extra:?}");
    // Nor does it reach the OS through std: no socket, thread, clock or file.
    let forbidden = [
        "std::net",
        "std::thread",
        "std::time",
        "std::fs",
        "std::process",
        "SystemTime",
    ];
    for (path, line_no, line) in code_lines(&root().join("crates/canopen/src")) {
        for f in forbidden {
            assert!(
                !line.contains(f),
                "{}:{line_no} uses {f}: {line}",
                path.display()
            );
        }
    }
}

#[test]
fn root_modules_use_only_lower_layers() {
    let layer: BTreeMap<&str, u8> = MODULE_LAYERS.iter().copied().collect();
    let src = root().join("src");
    let mut on_disk = BTreeSet::new();
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let name = match (path.is_dir(), path.extension()) {
            (true, _) => path.file_name().unwrap().to_str().unwrap().to_owned(),
            (false, Some(e)) if e == "rs" => path.file_stem().unwrap().to_str().unwrap().to_owned(),
            _ => continue,
        };
        if name != "lib" && name != "main" {
            on_disk.insert(name);
        }
    }
    let listed: BTreeSet<String> = layer.keys().map(|s| (*s).to_owned()).collect();
    assert_eq!(on_disk, listed, "src/ modules and MODULE_LAYERS differ");

    let mut wrong = BTreeSet::new();
    for (module, &own) in &layer {
        let dir = src.join(module);
        let files = if dir.is_dir() {
            dir
        } else {
            src.join(format!("{module}.rs"))
        };
        for (path, line_no, line) in code_lines(&files) {
            for used in crate_paths(&line) {
                if used == *module {
                    continue;
                }
                let Some(&theirs) = layer.get(used.as_str()) else {
                    panic!("{}:{line_no}: crate::{used} is no module", path.display());
                };
                if theirs >= own {
                    wrong.insert(format!(
                        "{module} (layer {own}) -> {used} (layer {theirs}) at {}:{line_no}",
                        path.strip_prefix(root()).unwrap_or(&path).display()
                    ));
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "module edges that point up or sideways:\n{}",
        wrong.into_iter().collect::<Vec<_>>().join("\n")
    );
}

/// The first segments after each `crate::` on a line, with `crate::{a, b::c}` groups split.
fn crate_paths(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("crate::") {
        // `$crate::` (macros) and `hilgate_crate::` are not this crate's paths.
        let before = rest[..i].chars().next_back();
        rest = &rest[i + "crate::".len()..];
        if before.is_some_and(|c| c == '$' || c == '_' || c.is_alphanumeric()) {
            continue;
        }
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            for item in group[..end].split(',') {
                let seg = ident(item.trim_start());
                if !seg.is_empty() {
                    out.push(seg);
                }
            }
        } else {
            let seg = ident(rest);
            if !seg.is_empty() {
                out.push(seg);
            }
        }
    }
    out
}

fn ident(s: &str) -> String {
    s.chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect()
}

/// The lines of every `.rs` file under `path` (or of `path` itself) with comments removed:
/// a `//` comment to the end of the line (doc comments included) is prose, not an import.
fn code_lines(path: &Path) -> Vec<(PathBuf, usize, String)> {
    let mut files = Vec::new();
    collect(path, &mut files);
    let mut out = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        for (i, line) in text.lines().enumerate() {
            let code = match line.find("//") {
                Some(c) => &line[..c],
                None => line,
            };
            if !code.trim().is_empty() {
                out.push((f.clone(), i + 1, code.to_owned()));
            }
        }
    }
    out
}

fn collect(path: &Path, out: &mut Vec<PathBuf>) {
    if path.is_dir() {
        let mut entries: Vec<_> = std::fs::read_dir(path)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for e in entries {
            collect(&e, out);
        }
    } else if path.extension().is_some_and(|e| e == "rs") {
        out.push(path.to_owned());
    }
}

#[test]
fn the_path_scanner_sees_single_and_grouped_imports() {
    assert_eq!(crate_paths("use crate::run::calibrate::X;"), ["run"]);
    assert_eq!(
        crate_paths("use crate::{gateway::Gateway, trajectory};"),
        ["gateway", "trajectory"]
    );
    assert_eq!(
        crate_paths("let x = crate::control::f(crate::run::g());"),
        ["control", "run"]
    );
    assert!(crate_paths("$crate::foo!()").is_empty());
    assert!(crate_paths("use hilgate::run;").is_empty());
}

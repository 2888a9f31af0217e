//! ARCHITECTURE.md draws the workspace's crate graph twice (a matrix of every edge, and its
//! transitive reduction by layers). Both are read back here and held against what Cargo resolves,
//! so that a dependency added or dropped fails until the figures say it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;

/// `crate -> dependency` among workspace members: (normal, dev-only).
type Edges = (BTreeSet<(String, String)>, BTreeSet<(String, String)>);

fn workspace_root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap()
}

fn cargo_edges() -> Edges {
    let out = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--offline"])
        .current_dir(workspace_root())
        .output()
        .expect("running cargo metadata");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let members: BTreeSet<&str> = m["workspace_members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let names: BTreeMap<&str, &str> = m["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["id"].as_str().unwrap(), p["name"].as_str().unwrap()))
        .collect();
    let (mut normal, mut dev) = (BTreeSet::new(), BTreeSet::new());
    for node in m["resolve"]["nodes"].as_array().unwrap() {
        let id = node["id"].as_str().unwrap();
        if !members.contains(id) {
            continue;
        }
        for d in node["deps"].as_array().unwrap() {
            let pkg = d["pkg"].as_str().unwrap();
            if !members.contains(pkg) {
                continue;
            }
            let kinds: BTreeSet<Option<&str>> = d["dep_kinds"]
                .as_array()
                .unwrap()
                .iter()
                .map(|k| k["kind"].as_str())
                .collect();
            let edge = (names[id].to_string(), names[pkg].to_string());
            if kinds.contains(&None) {
                normal.insert(edge);
            } else if kinds.contains(&Some("dev")) {
                dev.insert(edge);
            }
        }
    }
    (normal, dev)
}

fn architecture() -> String {
    std::fs::read_to_string(workspace_root().join("ARCHITECTURE.md")).unwrap()
}

/// The figure (fenced block) that follows `after` in the document.
fn figure<'a>(doc: &'a str, after: &str) -> Vec<&'a str> {
    let start = doc
        .find(after)
        .unwrap_or_else(|| panic!("ARCHITECTURE.md has no {after:?}"));
    doc[start..]
        .lines()
        .skip_while(|l| *l != "```")
        .skip(1)
        .take_while(|l| *l != "```")
        .collect()
}

/// A column's or an arrow's short name back to the crate's.
fn full(short: &str) -> String {
    if short == "deltactl" {
        short.to_string()
    } else {
        format!("delta-{short}")
    }
}

#[test]
fn the_dependency_matrix_is_cargo_s_graph() {
    let doc = architecture();
    let lines = figure(&doc, "Every edge (");
    let (header, rows): (Vec<&str>, Vec<&str>) =
        lines.into_iter().partition(|l| l.starts_with(' '));
    let columns: Vec<String> = header
        .iter()
        .filter_map(|l| l.rsplit(['│', ' ']).next().filter(|n| !n.is_empty()))
        .map(full)
        .collect();
    let (mut normal, mut dev) = (BTreeSet::new(), BTreeSet::new());
    let mut listed = BTreeSet::new();
    for row in &rows {
        let mut cells = row.split_whitespace();
        let name = cells.next().unwrap().to_string();
        let cells: Vec<&str> = cells.collect();
        assert_eq!(cells.len(), columns.len(), "row {name}: {row:?}");
        for (column, cell) in columns.iter().zip(&cells) {
            match *cell {
                "●" => normal.insert((name.clone(), column.clone())),
                "d" => dev.insert((name.clone(), column.clone())),
                "·" => false,
                other => panic!("row {name}, column {column}: {other:?}"),
            };
            if *cell == "●" {
                assert!(
                    listed.contains(column),
                    "row {name} depends on {column}, listed below it"
                );
            }
        }
        listed.insert(name);
    }
    let (cargo_normal, cargo_dev) = cargo_edges();
    assert_eq!(normal, cargo_normal, "normal dependencies (drawn vs cargo)");
    assert_eq!(dev, cargo_dev, "dev-only dependencies (drawn vs cargo)");
    let counted = format!(
        "Every edge ({} normal, {} dev-only)",
        cargo_normal.len(),
        cargo_dev.len()
    );
    assert!(
        doc.contains(&counted),
        "ARCHITECTURE.md should say {counted:?}"
    );
}

#[test]
fn the_layers_are_the_transitive_reduction_of_cargo_s_graph() {
    let (normal, _) = cargo_edges();
    let mut deps: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for (a, b) in &normal {
        deps.entry(a).or_default().insert(b);
        deps.entry(b).or_default();
    }
    fn reach<'a>(n: &'a str, deps: &BTreeMap<&'a str, BTreeSet<&'a str>>) -> BTreeSet<&'a str> {
        let mut seen = BTreeSet::new();
        let mut todo: Vec<&str> = deps[n].iter().copied().collect();
        while let Some(d) = todo.pop() {
            if seen.insert(d) {
                todo.extend(deps[d].iter().copied());
            }
        }
        seen
    }
    let reduced: BTreeSet<(String, String)> = deps
        .iter()
        .flat_map(|(n, ds)| {
            ds.iter()
                .filter(|d| !ds.iter().any(|o| o != *d && reach(o, &deps).contains(*d)))
                .map(|d| (n.to_string(), d.to_string()))
                .collect::<Vec<_>>()
        })
        .collect();

    let doc = architecture();
    let mut drawn = BTreeSet::new();
    let mut roots = BTreeSet::new();
    for line in figure(&doc, "The same graph by layers") {
        let body = line.get(4..).unwrap_or_default();
        match body.split_once("─►") {
            Some((name, arrows)) => {
                for d in arrows.split(',') {
                    drawn.insert((name.trim().to_string(), full(d.trim())));
                }
            }
            None => roots.extend(body.split_whitespace().map(str::to_string)),
        }
    }
    assert_eq!(
        drawn, reduced,
        "the layers' arrows (drawn vs reduced cargo graph)"
    );
    let leaves: BTreeSet<String> = deps
        .iter()
        .filter(|(_, ds)| ds.is_empty())
        .map(|(n, _)| n.to_string())
        .collect();
    assert_eq!(roots, leaves, "layer 0 (crates that depend on none)");
    let counted = format!("({} of the {} edges;", reduced.len(), normal.len());
    assert!(
        doc.contains(&counted),
        "ARCHITECTURE.md should say {counted:?}"
    );
}

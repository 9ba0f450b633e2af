//! The crate's map: reads `src/` and checks that imports between top-level
//! modules run one way (no cycle), and that `pipeline/` (the runtime)
//! names no other module of the crate. A module is a folder `src/X/` or a
//! file `src/X.rs`; an import is any `crate::X` (or `crate::{X, …}`) in
//! code, tests included, comments excluded.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use crate::util::repo_root;

type Graph = BTreeMap<String, BTreeMap<String, BTreeSet<PathBuf>>>;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("dir entry").path())
        .collect();
    entries.sort();
    for path in entries {
        if path.file_name().is_some_and(|n| n == "node_modules") {
            continue;
        }
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// What lives in `src/` without being a module of the crate: the build
/// script and the studio page's JavaScript (with its `node_modules`).
const NOT_MODULES: &[&str] = &["build", "web"];

/// The top-level modules of the crate in `src`.
fn top_modules(src: &Path) -> BTreeSet<String> {
    let mut modules = BTreeSet::new();
    for entry in std::fs::read_dir(src).expect("src") {
        let path = entry.expect("entry").path();
        let name = path
            .file_stem()
            .expect("name")
            .to_string_lossy()
            .to_string();
        if NOT_MODULES.contains(&name.as_str()) {
            continue;
        }
        if path.is_dir()
            || (path.extension().is_some_and(|e| e == "rs") && name != "lib" && name != "main")
        {
            modules.insert(name);
        }
    }
    modules
}

/// `text` without `//` comments (doc comments included) and string
/// literals' contents: a comment may mention a module it does not use.
fn code_only(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let mut in_string = false;
        let mut prev = '\0';
        let mut kept = String::new();
        let chars: Vec<char> = line.chars().collect();
        let mut i = 0;
        while i < chars.len() {
            let c = chars[i];
            if !in_string && c == '/' && chars.get(i + 1) == Some(&'/') {
                break;
            }
            if c == '"' && prev != '\\' {
                in_string = !in_string;
            }
            if !in_string {
                kept.push(c);
            }
            prev = c;
            i += 1;
        }
        out.push_str(&kept);
        out.push('\n');
    }
    out
}

/// The top-level modules `code` imports through `crate::`.
fn imports(code: &str) -> BTreeSet<String> {
    let mut found = BTreeSet::new();
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    for (at, _) in code.match_indices("crate::") {
        let rest = &code[at + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            // `crate::{a::b, c}`: the first segment of every item.
            let end = group.find('}').unwrap_or(group.len());
            for item in group[..end].split(',') {
                let name = ident(item.trim());
                if !name.is_empty() {
                    found.insert(name);
                }
            }
        } else {
            let name = ident(rest);
            if !name.is_empty() {
                found.insert(name);
            }
        }
    }
    found
}

fn import_graph(src: &Path) -> Graph {
    let modules = top_modules(src);
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let mut graph = Graph::new();
    for file in files {
        let rel = file.strip_prefix(src).expect("under src");
        let first = rel.components().next().expect("component");
        let first = first.as_os_str().to_string_lossy();
        let from = first.trim_end_matches(".rs").to_string();
        if !modules.contains(&from) {
            continue; // lib.rs, main.rs
        }
        let text = std::fs::read_to_string(&file).expect("source");
        let edges = graph.entry(from.clone()).or_default();
        for to in imports(&code_only(&text)) {
            if to != from && modules.contains(&to) {
                edges.entry(to).or_default().insert(rel.to_path_buf());
            }
        }
    }
    graph
}

/// A cycle of the graph as a path `a → b → … → a`, if there is one.
fn find_cycle(graph: &Graph) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &Graph,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(node.to_string(), 1);
        stack.push(node.to_string());
        for next in graph.get(node).into_iter().flat_map(|e| e.keys()) {
            match state.get(next.as_str()).copied().unwrap_or(0) {
                1 => {
                    let start = stack.iter().position(|n| n == next).expect("on stack");
                    let mut cycle = stack[start..].to_vec();
                    cycle.push(next.clone());
                    return Some(cycle);
                }
                0 => {
                    if let Some(cycle) = visit(next, graph, state, stack) {
                        return Some(cycle);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(node.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for node in graph.keys() {
        if state.get(node.as_str()).copied().unwrap_or(0) == 0 {
            let mut stack = Vec::new();
            if let Some(cycle) = visit(node, graph, &mut state, &mut stack) {
                return Some(cycle);
            }
        }
    }
    None
}

fn describe(graph: &Graph, cycle: &[String]) -> String {
    cycle
        .windows(2)
        .map(|w| {
            let files: Vec<String> = graph[&w[0]][&w[1]]
                .iter()
                .map(|p| p.display().to_string())
                .collect();
            format!("{} → {} ({})", w[0], w[1], files.join(", "))
        })
        .collect::<Vec<_>>()
        .join("\n  ")
}

#[test]
fn the_checker_sees_imports_and_cycles() {
    let code = code_only(
        "use crate::a::X;\n// crate::b in a comment\nlet s = \"crate::c\";\nuse crate::{d::Y, e};\n",
    );
    let found: Vec<String> = imports(&code).into_iter().collect();
    assert_eq!(found, ["a", "d", "e"]);
    fn edge(graph: &mut Graph, a: &str, b: &str) {
        graph
            .entry(a.into())
            .or_default()
            .entry(b.into())
            .or_default()
            .insert(PathBuf::from(format!("{a}.rs")));
    }
    let mut graph = Graph::new();
    edge(&mut graph, "x", "y");
    edge(&mut graph, "y", "z");
    assert_eq!(find_cycle(&graph), None);
    edge(&mut graph, "z", "x");
    assert!(find_cycle(&graph).is_some_and(|c| c.len() == 4));
}

#[test]
fn top_level_modules_import_one_way() {
    let src = repo_root().join("src");
    let graph = import_graph(&src);
    // The map is read at all: the wiring imports the stages.
    assert!(
        graph
            .get("daemon")
            .is_some_and(|e| e.contains_key("segment") && e.contains_key("pipeline")),
        "the import reader found no daemon → segment/pipeline imports: {graph:?}"
    );
    if let Some(cycle) = find_cycle(&graph) {
        panic!(
            "import cycle between top-level modules:\n  {}",
            describe(&graph, &cycle)
        );
    }
}

#[test]
fn the_pipeline_runtime_names_no_other_module() {
    let src = repo_root().join("src");
    let modules = top_modules(&src);
    assert!(
        modules.contains("pipeline") && modules.len() > 5,
        "{modules:?}"
    );
    let mut files = Vec::new();
    rust_files(&src.join("pipeline"), &mut files);
    assert!(!files.is_empty());
    let mut named = Vec::new();
    for file in files {
        let text = std::fs::read_to_string(&file).expect("source");
        // Comments too: the runtime's docs should not lean on the domain.
        for module in imports(&text) {
            if module != "pipeline" && modules.contains(&module) {
                named.push(format!("{}: crate::{module}", file.display()));
            }
        }
    }
    assert!(
        named.is_empty(),
        "pipeline/ names domain modules:\n{}",
        named.join("\n")
    );
}

#[test]
fn nothing_cites_a_document_outside_the_repository() {
    let root = repo_root();
    let mut files = Vec::new();
    rust_files(&root.join("src"), &mut files);
    rust_files(&root.join("tests"), &mut files);
    files.push(root.join("README.md"));
    files.push(root.join("config/default.toml"));
    let this_file = root.join("tests/it/layout.rs");
    let mut citing = Vec::new();
    for file in files.iter().filter(|f| **f != this_file) {
        let text = std::fs::read_to_string(file).expect("readable");
        for (n, line) in text.lines().enumerate() {
            if line.contains("DESIGN") || line.contains("../shared/DESIGN") {
                citing.push(format!("{}:{}: {line}", file.display(), n + 1));
            }
        }
    }
    assert!(
        citing.is_empty(),
        "cites a document outside the repository:\n{}",
        citing.join("\n")
    );
}

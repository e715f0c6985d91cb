//! The structure rules of the source tree (issue 12), checked on every test run: no import
//! circle between modules, no file over `MAX_FILE_LINES` lines outside tests, no function over
//! `MAX_FN_LINES` lines, and every module's first line a doc comment saying what it is for.
//!
//! What already breaks a rule is listed, one finding a line, in `.ci/structure-debt`; the
//! check fails on any finding not listed there and on any listed finding that is gone (so the
//! list only shrinks). Test code (inline `#[cfg(test)]` modules, `tests.rs`, `*_tests.rs`) is
//! not checked.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Longest source file, in lines outside test code.
const MAX_FILE_LINES: usize = 800;
/// Longest function, in lines from its signature to its closing brace.
const MAX_FN_LINES: usize = 80;
/// The library crates whose modules are checked, with their source roots.
const CRATES: [(&str, &str); 4] = [
    ("shared", "shared/src"),
    ("firmware", "firmware/src"),
    ("sitl", "sitl/src"),
    ("tools", "tools/src"),
];
/// Other source roots checked for size only (the board shells).
const SIZE_ONLY: [&str; 1] = ["firmware/boards"];

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        panic!("cannot read {}", dir.display());
    };
    let mut entries: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn is_test_file(path: &Path) -> bool {
    let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    name == "tests" || name.ends_with("_tests")
}

/// The module path of a file under a crate root: `a/b.rs` and `a/b/mod.rs` are `a::b`.
fn module_of(root: &Path, file: &Path) -> Vec<String> {
    let relative = file.strip_prefix(root).expect("file under its root");
    let mut parts: Vec<String> = relative
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().unwrap_or_default();
    let stem = last.trim_end_matches(".rs");
    if !matches!(stem, "mod" | "lib" | "main") {
        parts.push(stem.to_string());
    }
    parts
}

/// The text outside inline `#[cfg(test)]` items, line by line (test lines become empty, so
/// line numbers stay).
fn without_tests(text: &str) -> Vec<String> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::with_capacity(lines.len());
    let mut i = 0;
    while i < lines.len() {
        if lines[i].trim() == "#[cfg(test)]" {
            // Skip the attribute and the item after it, to its matching brace or semicolon.
            let mut depth = 0i32;
            let mut opened = false;
            while i < lines.len() {
                for c in code_chars(lines[i]) {
                    match c {
                        '{' => {
                            depth += 1;
                            opened = true;
                        }
                        '}' => depth -= 1,
                        _ => {}
                    }
                }
                let ends =
                    (opened && depth <= 0) || (!opened && lines[i].trim_end().ends_with(';'));
                out.push(String::new());
                i += 1;
                if ends {
                    break;
                }
            }
            continue;
        }
        out.push(lines[i].to_string());
        i += 1;
    }
    out
}

/// The characters of a line that are code: no comment, no string or character literal.
fn code_chars(line: &str) -> Vec<char> {
    let chars: Vec<char> = line.chars().collect();
    let mut out = Vec::with_capacity(chars.len());
    let mut i = 0;
    let mut in_string = false;
    while i < chars.len() {
        let c = chars[i];
        if in_string {
            match c {
                '\\' => i += 1,
                '"' => in_string = false,
                _ => {}
            }
        } else if c == '/' && chars.get(i + 1) == Some(&'/') {
            break;
        } else if c == '"' {
            in_string = true;
        } else if c == '\'' && chars.get(i + 2) == Some(&'\'') {
            i += 2;
        } else if c == '\'' && chars.get(i + 1) == Some(&'\\') && chars.get(i + 3) == Some(&'\'') {
            i += 3;
        } else {
            out.push(c);
        }
        i += 1;
    }
    out
}

/// Every path a `use` tree names, flattened: `crate::{a, b::c}` gives `crate::a`, `crate::b::c`.
fn flatten_use(tree: &str, prefix: &str, out: &mut Vec<String>) {
    let tree = tree.trim();
    if let Some(open) = tree.find('{') {
        let head = tree[..open].trim_end_matches("::");
        let inner = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
        let base = join(prefix, head);
        let mut depth = 0;
        let mut start = 0;
        for (i, c) in inner.char_indices() {
            match c {
                '{' => depth += 1,
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    flatten_use(&inner[start..i], &base, out);
                    start = i + 1;
                }
                _ => {}
            }
        }
        flatten_use(&inner[start..], &base, out);
    } else if !tree.is_empty() {
        let path = tree.split(" as ").next().unwrap_or(tree).trim();
        out.push(join(prefix, path));
    }
}

fn join(prefix: &str, path: &str) -> String {
    match (prefix.is_empty(), path.is_empty()) {
        (true, _) => path.to_string(),
        (_, true) => prefix.to_string(),
        _ => format!("{prefix}::{path}"),
    }
}

/// The module paths (`crate::`, `super::` and `self::` ones) a file's code refers to.
fn references(code: &[String]) -> Vec<String> {
    let text: String = code
        .iter()
        .map(|l| code_chars(l).into_iter().collect::<String>())
        .collect::<Vec<_>>()
        .join("\n");
    let mut out = Vec::new();
    let mut rest = text.as_str();
    // `use` statements, possibly over several lines.
    while let Some(at) = rest.find("use ") {
        let before = rest[..at].chars().next_back();
        rest = &rest[at + 4..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let end = rest.find(';').unwrap_or(rest.len());
        let tree: String = rest[..end].split_whitespace().collect();
        flatten_use(&tree, "", &mut out);
    }
    // Paths written in place: `crate::x::y`, `super::x`.
    for start in ["crate::", "super::"] {
        let mut from = 0;
        while let Some(at) = text[from..].find(start) {
            let begin = from + at;
            let path: String = text[begin..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
                .collect();
            out.push(path.trim_end_matches(':').to_string());
            from = begin + start.len();
        }
    }
    out.retain(|p| p.starts_with("crate::") || p.starts_with("super::"));
    out
}

/// The known module a reference from `module` points into, if any.
fn resolve(
    module: &[String],
    is_dir_module: bool,
    path: &str,
    known: &BTreeSet<Vec<String>>,
) -> Option<Vec<String>> {
    let mut segments: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
    let mut target: Vec<String> = Vec::new();
    match segments.first() {
        Some(&"crate") => {
            segments.remove(0);
        }
        Some(&"super") => {
            // In `a/b.rs` (module a::b), `super` is `a`; in `a/b/mod.rs` it is also `a`.
            let _ = is_dir_module;
            target = module.to_vec();
            while segments.first() == Some(&"super") {
                segments.remove(0);
                target.pop();
            }
        }
        _ => return None,
    }
    for s in segments {
        target.push(s.to_string());
    }
    while !target.is_empty() && !known.contains(&target) {
        target.pop();
    }
    (!target.is_empty()).then_some(target)
}

fn is_prefix(a: &[String], b: &[String]) -> bool {
    a.len() <= b.len() && b[..a.len()] == *a
}

/// Tarjan's strongly connected components of size two or more.
fn circles(edges: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Vec<Vec<Vec<String>>> {
    struct State<'a> {
        edges: &'a BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        index: BTreeMap<Vec<String>, usize>,
        low: BTreeMap<Vec<String>, usize>,
        stack: Vec<Vec<String>>,
        on_stack: BTreeSet<Vec<String>>,
        next: usize,
        out: Vec<Vec<Vec<String>>>,
    }
    fn visit(s: &mut State<'_>, v: &Vec<String>) {
        s.index.insert(v.clone(), s.next);
        s.low.insert(v.clone(), s.next);
        s.next += 1;
        s.stack.push(v.clone());
        s.on_stack.insert(v.clone());
        let targets: Vec<Vec<String>> = s
            .edges
            .get(v)
            .map(|t| t.iter().cloned().collect())
            .unwrap_or_default();
        for w in targets {
            if !s.index.contains_key(&w) {
                visit(s, &w);
                let low = s.low[v].min(s.low[&w]);
                s.low.insert(v.clone(), low);
            } else if s.on_stack.contains(&w) {
                let low = s.low[v].min(s.index[&w]);
                s.low.insert(v.clone(), low);
            }
        }
        if s.low[v] == s.index[v] {
            let mut component = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on_stack.remove(&w);
                let done = &w == v;
                component.push(w);
                if done {
                    break;
                }
            }
            if component.len() > 1 {
                component.sort();
                s.out.push(component);
            }
        }
    }
    let mut state = State {
        edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on_stack: BTreeSet::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in edges.keys() {
        if !state.index.contains_key(v) {
            visit(&mut state, v);
        }
    }
    state.out
}

/// Functions longer than [`MAX_FN_LINES`]: `(name, lines)`.
fn long_functions(code: &[String]) -> Vec<(String, usize)> {
    let mut out = Vec::new();
    for (i, line) in code.iter().enumerate() {
        let trimmed = line.trim_start();
        let mut words = trimmed.split_whitespace().peekable();
        let mut saw_fn = false;
        for w in words.by_ref() {
            if w == "fn" {
                saw_fn = true;
                break;
            }
            let qualifier = w.starts_with("pub")
                || matches!(
                    w,
                    "const" | "async" | "unsafe" | "extern" | "\"C\"" | "default"
                );
            if !qualifier {
                break;
            }
        }
        if !saw_fn {
            continue;
        }
        let name: String = words
            .next()
            .unwrap_or("")
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let mut depth = 0i32;
        let mut opened = false;
        let mut end = None;
        'scan: for (j, l) in code.iter().enumerate().skip(i) {
            for c in code_chars(l) {
                match c {
                    '{' => {
                        depth += 1;
                        opened = true;
                    }
                    '}' => depth -= 1,
                    ';' if !opened => break 'scan,
                    _ => {}
                }
                if opened && depth == 0 {
                    end = Some(j);
                    break 'scan;
                }
            }
        }
        if let Some(end) = end {
            let lines = end - i + 1;
            if lines > MAX_FN_LINES {
                out.push((name, lines));
            }
        }
    }
    out
}

/// Error types (`pub enum ...Error`, `pub struct ...Error`) of a crate with neither a `Display` impl nor a
/// `thiserror` derive.
fn errors_without_display(modules: &BTreeMap<Vec<String>, PathBuf>) -> Vec<String> {
    let texts: Vec<String> = modules
        .values()
        .map(|f| std::fs::read_to_string(f).unwrap_or_default())
        .collect();
    let mut out = Vec::new();
    for text in &texts {
        let lines: Vec<&str> = text.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            let trimmed = line.trim_start();
            let Some(rest) = trimmed
                .strip_prefix("pub enum ")
                .or_else(|| trimmed.strip_prefix("pub struct "))
            else {
                continue;
            };
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !name.ends_with("Error") {
                continue;
            }
            let derived = lines[i.saturating_sub(4)..i]
                .iter()
                .any(|l| l.contains("derive(") && l.contains("Error"));
            let display = format!("Display for {name} ");
            let implemented = texts.iter().any(|t| t.contains(&display));
            if !derived && !implemented {
                out.push(name);
            }
        }
    }
    out
}

fn rel(path: &Path) -> String {
    path.strip_prefix(workspace())
        .unwrap_or(path)
        .to_string_lossy()
        .replace('\\', "/")
}

/// Every finding of the tree, as the lines of `.ci/structure-debt`.
fn findings() -> BTreeSet<String> {
    let root = workspace();
    let mut found = BTreeSet::new();
    let mut size_files = Vec::new();
    for dir in SIZE_ONLY {
        rust_files(&root.join(dir), &mut size_files);
    }
    for (krate, src) in CRATES {
        let src = root.join(src);
        let mut files = Vec::new();
        rust_files(&src, &mut files);
        files.retain(|f| !is_test_file(f));
        let modules: BTreeMap<Vec<String>, PathBuf> = files
            .iter()
            .filter(|f| f.file_name().is_some_and(|n| n != "main.rs"))
            .map(|f| (module_of(&src, f), f.clone()))
            .collect();
        let known: BTreeSet<Vec<String>> = modules.keys().cloned().collect();
        let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
        for (module, file) in &modules {
            let text = std::fs::read_to_string(file)
                .unwrap_or_else(|e| panic!("reading {}: {e}", file.display()));
            let code = without_tests(&text);
            let is_dir_module = file.file_name().is_some_and(|n| n == "mod.rs");
            for reference in references(&code) {
                let Some(target) = resolve(module, is_dir_module, &reference, &known) else {
                    continue;
                };
                // A module and its own ancestors or descendants are one unit (a parent
                // declares and re-exports its children; children use their parent).
                if is_prefix(&target, module) || is_prefix(module, &target) {
                    continue;
                }
                edges.entry(module.clone()).or_default().insert(target);
            }
            let first = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
            if !first.starts_with("//!") {
                found.insert(format!("doc {}", rel(file)));
            }
        }
        for name in errors_without_display(&modules) {
            found.insert(format!("display {krate}::{name}"));
        }
        for component in circles(&edges) {
            let names: Vec<String> = component
                .iter()
                .map(|m| format!("{krate}::{}", m.join("::")))
                .collect();
            found.insert(format!("circle {}", names.join(" ")));
        }
        size_files.extend(files);
    }
    for file in size_files {
        if is_test_file(&file) {
            continue;
        }
        let text = std::fs::read_to_string(&file)
            .unwrap_or_else(|e| panic!("reading {}: {e}", file.display()));
        let code = without_tests(&text);
        let lines = code
            .iter()
            .rposition(|l| !l.trim().is_empty())
            .map_or(0, |n| n + 1);
        if lines > MAX_FILE_LINES {
            found.insert(format!("size {}", rel(&file)));
        }
        for (name, _) in long_functions(&code) {
            found.insert(format!("fn {} {name}", rel(&file)));
        }
    }
    found
}

#[test]
fn the_tree_keeps_its_structure_rules() {
    let debt_path = workspace().join(".ci/structure-debt");
    let debt_text = std::fs::read_to_string(&debt_path)
        .unwrap_or_else(|e| panic!("reading {}: {e}", debt_path.display()));
    let debt: BTreeSet<String> = debt_text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(str::to_string)
        .collect();
    let found = findings();
    let new: Vec<&String> = found.difference(&debt).collect();
    let gone: Vec<&String> = debt.difference(&found).collect();
    assert!(
        new.is_empty() && gone.is_empty(),
        "structure rules (files <= {MAX_FILE_LINES} lines, functions <= {MAX_FN_LINES} lines, \
         no import circle, a module doc line):\n  new findings (fix them):\n    {}\n  \
         listed in .ci/structure-debt but fixed (delete the line):\n    {}",
        new.iter()
            .map(|s| s.as_str())
            .collect::<Vec<_>>()
            .join("\n    "),
        gone.iter()
            .map(|s| s.as_str())
            .collect::<Vec<_>>()
            .join("\n    ")
    );
}

#[test]
fn the_checker_finds_circles_long_functions_and_uses() {
    let m = |s: &str| -> Vec<String> { s.split("::").map(str::to_string).collect() };
    let mut edges = BTreeMap::new();
    edges.insert(m("a"), BTreeSet::from([m("b")]));
    edges.insert(m("b"), BTreeSet::from([m("c")]));
    edges.insert(m("c"), BTreeSet::from([m("a")]));
    edges.insert(m("d"), BTreeSet::from([m("a")]));
    assert_eq!(circles(&edges), vec![vec![m("a"), m("b"), m("c")]]);

    let mut out = Vec::new();
    flatten_use("crate::{a::{b,c},d as e}", "", &mut out);
    assert_eq!(out, ["crate::a::b", "crate::a::c", "crate::d"]);

    let known = BTreeSet::from([m("planning"), m("planning::voxel"), m("flight")]);
    let from = m("planning::evidence");
    assert_eq!(
        resolve(&from, false, "super::voxel::Voxel", &known),
        Some(m("planning::voxel"))
    );
    assert_eq!(
        resolve(&from, false, "crate::flight::FlightConfig", &known),
        Some(m("flight"))
    );

    let mut body = vec!["pub fn long() {".to_string()];
    body.extend((0..MAX_FN_LINES).map(|_| "    let s = \"}\"; // }".to_string()));
    body.push("}".to_string());
    body.push("fn short() -> u8 { 1 }".to_string());
    assert_eq!(
        long_functions(&body),
        vec![("long".to_string(), MAX_FN_LINES + 2)]
    );

    let text = "fn a() {}\n#[cfg(test)]\nmod tests {\n    use crate::x;\n}\nfn b() {}";
    let kept = without_tests(text);
    assert_eq!(kept.len(), 6);
    assert!(references(&kept).is_empty());
}

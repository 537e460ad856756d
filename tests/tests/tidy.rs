//! Invariants of the source tree, checked by reading it as text (after rust-analyzer's
//! `tidy` test): a broken one fails here naming file, line and rule.
//!
//! Each rule is a pure `check_*(path, text)` over one file, so the planted violations at
//! the end run the very code the walk over the tree does. The checks read code with its
//! comments and string literals blanked out (or, for SQL, only the string literals),
//! which is what keeps a doc comment about "the select loop" from counting as SQL.

use std::fmt;
use std::path::Path;

/// The packages whose sources are checked, relative to the workspace root.
const PACKAGES: &[&str] = &["core", "server", "bridge", "tls", "demo", "bench", "tests"];

/// Files outside `server/src/api/` that may import `api::` beyond the router and OpenAPI
/// assembly: none. The walk fails if a file here no longer imports `api::`, so it only
/// shrinks.
const API_IMPORT_ALLOWED_FOR_NOW: &[&str] = &[];

/// Files with a production function over [`MAX_FN_LINES`] lines, still to split. The walk
/// fails if one no longer has one, so the list only shrinks.
const LONG_FN_ALLOWED_FOR_NOW: &[&str] = &[];

/// Files over [`MAX_FILE_LINES`] production lines, still to split; it only shrinks too.
const LONG_FILE_ALLOWED_FOR_NOW: &[&str] = &[];

/// Files outside `server/src/db/` allowed to hold SQL. The load tool's storage baseline
/// inserts the server's rows with plain prepared statements on purpose: it measures raw
/// SQLite beside the server's own log writer code, so its SQL cannot live in `db/`.
const SQL_ALLOWED: &[&str] = &["bench/src/storage.rs"];

/// A broken rule at a line of a file.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Violation {
    path: String,
    line: usize,
    rule: &'static str,
    message: String,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let Violation {
            path,
            line,
            rule,
            message,
        } = self;
        write!(f, "{path}:{line}: [{rule}] {message}")
    }
}

/// A violation at byte `at` of `text`: the file, or a masked copy of it, which has the
/// same lines.
fn violation(path: &str, text: &str, at: usize, rule: &'static str, message: String) -> Violation {
    Violation {
        path: path.to_string(),
        line: text[..at].matches('\n').count() + 1,
        rule,
        message,
    }
}

// ---------------------------------------------------------------------------------------
// Reading Rust as text

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// A file's text twice over, line for line: `code` with comments and string literals
/// blanked, and `strings` with nothing but the contents of its string literals.
struct Masked {
    code: String,
    strings: String,
}

/// Where a raw string starting at `i` (`r"`, `r#"`, `br#"`, `cr"`...) opens: the index
/// of its opening quote and its number of `#`.
fn raw_string(chars: &[char], i: usize) -> Option<(usize, usize)> {
    let mut j = i;
    if matches!(chars.get(j), Some('b' | 'c')) {
        j += 1;
    }
    if chars.get(j) != Some(&'r') || (i > 0 && is_ident(chars[i - 1])) {
        return None;
    }
    let hashes = chars[j + 1..].iter().take_while(|&&c| c == '#').count();
    (chars.get(j + 1 + hashes) == Some(&'"')).then_some((j + 1 + hashes, hashes))
}

/// Splits a file into its code and its strings (see [`Masked`]).
fn mask(text: &str) -> Masked {
    let chars: Vec<char> = text.chars().collect();
    let (mut code, mut strings) = (String::new(), String::new());
    // What each character goes to: code, a string's contents, or neither (a comment or
    // a quote). Newlines go to both, so a position's line is the same in either.
    #[derive(Clone, Copy, PartialEq)]
    enum To {
        Code,
        String,
        Neither,
    }
    let mut put = |c: char, to: To| {
        let blank = if c == '\n' { '\n' } else { ' ' };
        code.push(if to == To::Code { c } else { blank });
        strings.push(if to == To::String { c } else { blank });
    };
    let at = |j: usize| chars.get(j).copied();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c == '/' && at(i + 1) == Some('/') {
            while i < chars.len() && chars[i] != '\n' {
                put(chars[i], To::Neither);
                i += 1;
            }
        } else if c == '/' && at(i + 1) == Some('*') {
            // Block comments nest.
            let mut depth = 0;
            while i < chars.len() {
                let step = match (chars[i], at(i + 1)) {
                    ('/', Some('*')) => {
                        depth += 1;
                        2
                    }
                    ('*', Some('/')) => {
                        depth -= 1;
                        2
                    }
                    _ => 1,
                };
                for _ in 0..step {
                    put(chars[i], To::Neither);
                    i += 1;
                }
                if depth == 0 {
                    break;
                }
            }
        } else if let Some((open, hashes)) = raw_string(&chars, i) {
            let closing: Vec<char> = std::iter::once('"')
                .chain("#".repeat(hashes).chars())
                .collect();
            (i..=open).for_each(|j| put(chars[j], To::Neither));
            i = open + 1;
            while i < chars.len() && !chars[i..].starts_with(&closing) {
                put(chars[i], To::String);
                i += 1;
            }
            for _ in 0..closing.len().min(chars.len() - i) {
                put(chars[i], To::Neither);
                i += 1;
            }
        } else if c == '"' {
            put(c, To::Neither);
            i += 1;
            while i < chars.len() && chars[i] != '"' {
                // An escape is blanked, so `\nSELECT` still shows the word.
                let to = if chars[i] == '\\' {
                    To::Neither
                } else {
                    To::String
                };
                if to == To::Neither && i + 1 < chars.len() {
                    put(chars[i], to);
                    i += 1;
                }
                put(chars[i], to);
                i += 1;
            }
            if i < chars.len() {
                put(chars[i], To::Neither);
                i += 1;
            }
        } else if c == '\'' && (at(i + 1) == Some('\\') || at(i + 2) == Some('\'')) {
            // A character literal, not a lifetime: blank it to its closing quote.
            let end = if at(i + 1) == Some('\\') {
                (i + 3..chars.len())
                    .find(|&j| chars[j] == '\'')
                    .unwrap_or(chars.len() - 1)
            } else {
                i + 2
            };
            (i..=end).for_each(|j| put(chars[j], To::Neither));
            i = end + 1;
        } else {
            put(c, To::Code);
            i += 1;
        }
    }
    Masked { code, strings }
}

/// Where `word` occurs in `hay` as a whole word or path (`File` but not `Profile`,
/// `rand::rng` but not `rand::rngs`).
fn find_word<'a>(hay: &'a str, word: &'a str) -> impl Iterator<Item = usize> + 'a {
    hay.match_indices(word)
        .map(|(at, _)| at)
        .filter(move |&at| {
            let joined_before = hay[..at].chars().next_back().is_some_and(is_ident);
            // `crate::{` ends where it ends; `File` must not run on into `FileName`.
            let joined_after = word.ends_with(is_ident)
                && hay[at + word.len()..].chars().next().is_some_and(is_ident);
            !joined_before && !joined_after
        })
}

/// The words of `text` (runs of identifier characters) with where each starts.
fn words(text: &str) -> Vec<(usize, &str)> {
    let mut out = Vec::new();
    let mut start = None;
    for (at, c) in text.char_indices().chain([(text.len(), ' ')]) {
        match (start, is_ident(c)) {
            (None, true) => start = Some(at),
            (Some(s), false) => {
                out.push((s, &text[s..at]));
                start = None;
            }
            _ => {}
        }
    }
    out
}

// ---------------------------------------------------------------------------------------
// The rules

/// Rule `sql`: SQL is written in `server/src/db/` (and `migrations/`), nowhere else in
/// the programs. A string literal holding SQL's uppercase statement keywords is SQL;
/// the house style writes SQL keywords in capitals, prose does not.
fn check_sql(path: &str, text: &str) -> Vec<Violation> {
    let in_scope = ["server/src/", "bench/src/", "bridge/src/", "demo/src/"]
        .iter()
        .any(|p| path.starts_with(p));
    if !in_scope || path.starts_with("server/src/db/") {
        return Vec::new();
    }
    // Statement shapes, word by word; `*` is any one word (a table's name).
    const STATEMENTS: &[&[&str]] = &[
        &["SELECT"],
        &["INSERT", "INTO"],
        &["INSERT", "OR"],
        &["REPLACE", "INTO"],
        &["UPDATE", "*", "SET"],
        &["DELETE", "FROM"],
        &["CREATE", "TABLE"],
        &["CREATE", "INDEX"],
        &["CREATE", "UNIQUE"],
        &["DROP", "TABLE"],
        &["ALTER", "TABLE"],
        &["PRAGMA"],
        &["VACUUM"],
        &["BEGIN", "IMMEDIATE"],
    ];
    let strings = mask(text).strings;
    let words = words(&strings);
    let mut found = Vec::new();
    for (i, &(at, _)) in words.iter().enumerate() {
        let matches = |shape: &&&[&str]| {
            shape.iter().enumerate().all(|(k, want)| {
                words
                    .get(i + k)
                    .is_some_and(|(_, w)| *want == "*" || w == want)
            })
        };
        if let Some(shape) = STATEMENTS.iter().find(matches) {
            let statement = shape.join(" ").replace('*', "...");
            found.push(violation(
                path,
                &strings,
                at,
                "sql",
                format!("SQL ({statement}) outside server/src/db/: move it into a db:: function"),
            ));
        }
    }
    found
}

/// Rule `core-io`: the core is sans-IO: no async runtime, clock, filesystem, network,
/// database, environment or global RNG in `core/src`. A seeded RNG is how it takes
/// randomness, and is allowed.
fn check_core_io(path: &str, text: &str) -> Vec<Violation> {
    if !path.starts_with("core/src/") {
        return Vec::new();
    }
    const FORBIDDEN: &[(&str, &str)] = &[
        ("tokio", "an async runtime"),
        ("async", "async"),
        ("SystemTime", "the clock"),
        ("UNIX_EPOCH", "the clock"),
        ("Instant", "the clock"),
        ("chrono", "the clock"),
        ("std::fs", "the filesystem"),
        ("File", "the filesystem"),
        ("OpenOptions", "the filesystem"),
        ("std::net", "the network"),
        ("TcpStream", "the network"),
        ("TcpListener", "the network"),
        ("UdpSocket", "the network"),
        ("sqlx", "a database"),
        ("rusqlite", "a database"),
        ("std::env", "the environment"),
        ("rand::rng", "the global RNG"),
        ("rand::random", "the global RNG"),
        ("rand::random_range", "the global RNG"),
        ("thread_rng", "the global RNG"),
        ("ThreadRng", "the global RNG"),
        ("OsRng", "the OS's RNG"),
        ("from_os_rng", "the OS's RNG"),
        ("from_entropy", "the OS's RNG"),
    ];
    let code = mask(text).code;
    let mut found: Vec<Violation> = FORBIDDEN
        .iter()
        .flat_map(|&(word, what)| find_word(&code, word).map(move |at| (at, word, what)))
        .map(|(at, word, what)| {
            let message = format!("`{word}` in the core reaches {what}; pass it in on the inputs");
            violation(path, &code, at, "core-io", message)
        })
        .collect();
    found.sort_by_key(|v| v.line);
    found
}

/// Rule `static-state`: the server keeps no mutable state in statics (it belongs in
/// `AppState`, where a test can make a fresh one): no `static mut`, no static behind a
/// lock, cell, atomic or lazy initialiser, no `thread_local!`.
fn check_static_state(path: &str, text: &str) -> Vec<Violation> {
    if !path.starts_with("server/src/") {
        return Vec::new();
    }
    const INTERIOR: &[&str] = &[
        "Mutex",
        "RwLock",
        "OnceLock",
        "LazyLock",
        "OnceCell",
        "Lazy",
        "RefCell",
        "Cell",
        "UnsafeCell",
    ];
    let code = mask(text).code;
    let mut found = Vec::new();
    for at in find_word(&code, "static") {
        if code[..at].ends_with('\'') {
            continue; // `'static`
        }
        let rest = &code[at + "static".len()..];
        let declared = &rest[..rest.find(['=', ';']).unwrap_or(rest.len())];
        let mutable = words(declared)
            .into_iter()
            .find(|&(_, w)| w == "mut" || INTERIOR.contains(&w) || w.starts_with("Atomic"));
        if let Some((_, what)) = mutable {
            let message = format!("static with `{what}`: mutable state belongs in AppState");
            found.push(violation(path, &code, at, "static-state", message));
        }
    }
    for at in find_word(&code, "thread_local") {
        let message = "thread_local!: mutable state belongs in AppState".to_string();
        found.push(violation(path, &code, at, "static-state", message));
    }
    found
}

/// The first of `names` the `{...}` group opening at `open` names at its top level, as
/// `api` in `use crate::{api, db}`.
fn group_names<'a>(code: &str, open: usize, names: &[&'a str]) -> Option<&'a str> {
    let mut depth = 0;
    let mut item = String::new();
    for c in code[open..].chars() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            _ => {}
        }
        let item_ends = depth == 0 || (depth == 1 && matches!(c, ',' | '{'));
        if item_ends {
            let first = words(&item).first().map(|&(_, w)| w);
            if let Some(name) = names.iter().find(|n| first == Some(**n)) {
                return Some(name);
            }
            item.clear();
            if depth == 0 {
                return None;
            }
        } else {
            item.push(c);
        }
    }
    None
}

/// Where `code` reaches `root::name` for any of `names`, directly or in a `root::{...}`
/// group, with the name reached.
fn paths_to<'a>(code: &str, root: &str, names: &[&'a str]) -> Vec<(usize, &'a str)> {
    let mut found = Vec::new();
    for name in names {
        let direct = format!("{root}::{name}");
        found.extend(find_word(code, &direct).map(|at| (at, *name)));
    }
    let group = format!("{root}::{{");
    for at in find_word(code, &group) {
        if let Some(name) = group_names(code, at + group.len() - 1, names) {
            found.push((at, name));
        }
    }
    found.sort();
    found
}

/// Rule `api-imports`: handlers are the API's edge, not a library: nothing in the server
/// outside `server/src/api/` imports `api::`, but the router and the OpenAPI document,
/// which are built from `api::ROUTES`, and the router's tests, which walk it.
fn check_api_imports(path: &str, text: &str) -> Vec<Violation> {
    const ASSEMBLY: &[&str] = &[
        "server/src/lib.rs",
        "server/src/openapi.rs",
        "server/src/router_tests.rs",
    ];
    if !path.starts_with("server/src/") || path.starts_with("server/src/api/") {
        return Vec::new();
    }
    if ASSEMBLY.contains(&path) {
        return Vec::new();
    }
    let code = mask(text).code;
    let mut found = Vec::new();
    for root in ["crate", "super", "wheelgrid_server"] {
        for (at, _) in paths_to(&code, root, &["api"]) {
            let message = "imports `api::` outside server/src/api/: what it needs belongs \
                           below the API (db::, core, a service)"
                .to_string();
            found.push(violation(path, &code, at, "api-imports", message));
        }
    }
    found.sort_by_key(|v| v.line);
    found
}

/// What `server/src/db/` may reach of the rest of the server: nothing. It is the bottom
/// of the server, below `auth`, the state, the services and the live side, which all
/// use it.
const ABOVE_DB: &[&str] = &[
    "api",
    "auth",
    "cache",
    "calibrate",
    "cli",
    "conn",
    "edge",
    "error",
    "extract",
    "guard",
    "live",
    "office",
    "offload",
    "openapi",
    "pages",
    "plot",
    "service",
    "state",
    "tls",
];

/// Rule `db-imports`: the database layer imports nothing above it (a stored name's enum,
/// such as `Role`, lives beside its column). Its tests may.
fn check_db_imports(path: &str, text: &str) -> Vec<Violation> {
    if !path.starts_with("server/src/db/") {
        return Vec::new();
    }
    let code = mask(production(text)).code;
    paths_to(&code, "crate", ABOVE_DB)
        .into_iter()
        .map(|(at, name)| {
            let message = format!(
                "server/src/db/ reaches `crate::{name}`, which is above it: move what it \
                 needs into db/ (or pass it in)"
            );
            violation(path, &code, at, "db-imports", message)
        })
        .collect()
}

/// What the live side may not see: the office's state, the prescription cache, the
/// placement of office work, the services and the adapters above them.
const ABOVE_LIVE: &[&str] = &["state", "cache", "office", "service", "api", "pages"];

/// Rule `live-imports`: `server/src/live/` is given the hub, the database and the office
/// threads; it never sees `AppState`, the cache, the fleet or the services.
fn check_live_imports(path: &str, text: &str) -> Vec<Violation> {
    if !path.starts_with("server/src/live/") {
        return Vec::new();
    }
    let code = mask(text).code;
    let mut found: Vec<Violation> = paths_to(&code, "crate", ABOVE_LIVE)
        .into_iter()
        .map(|(at, name)| {
            let message = format!(
                "the live side reaches `crate::{name}`: give it what it needs (the hub, the \
                 database, the office threads) instead"
            );
            violation(path, &code, at, "live-imports", message)
        })
        .collect();
    for word in ["AppState", "Fleet", "Placement"] {
        for at in find_word(&code, word) {
            let message = format!("the live side names `{word}`");
            found.push(violation(path, &code, at, "live-imports", message));
        }
    }
    found.sort_by_key(|v| v.line);
    found
}

/// Where office work's placement (and the fleet behind it) may be named: its seam,
/// `server/src/office/`, and the wiring that holds it.
const PLACEMENT_SEAM: &[&str] = &["server/src/state.rs", "server/src/lib.rs"];

/// Rule `placement`: the fleet and the placement type are named only inside the seam
/// (`server/src/office/`) and the wiring (`state.rs`, `lib.rs`); everything else asks
/// `state.placement`, never whether there is a fleet.
fn check_placement(path: &str, text: &str) -> Vec<Violation> {
    if !path.starts_with("server/src/")
        || path.starts_with("server/src/office/")
        || PLACEMENT_SEAM.contains(&path)
    {
        return Vec::new();
    }
    let code = mask(text).code;
    let mut found = Vec::new();
    for word in ["Fleet", "Placement", "office::fleet"] {
        for at in find_word(&code, word) {
            let message = format!(
                "`{word}` outside the placement seam: ask `state.placement` (server/src/office/mod.rs)"
            );
            found.push(violation(path, &code, at, "placement", message));
        }
    }
    found.sort_by_key(|v| v.line);
    found
}

/// The longest production function, in lines, of the server, the core and the bridge.
const MAX_FN_LINES: usize = 120;
/// The longest production file, in lines before its tests.
const MAX_FILE_LINES: usize = 1000;

/// Whether `path` is production code of the server, the core, the bridge or the two
/// small crates beside them (the TLS loading both use, and the demo above both).
fn is_production(path: &str) -> bool {
    let in_scope = [
        "server/src/",
        "core/src/",
        "bridge/src/",
        "tls/src/",
        "demo/src/",
    ]
    .iter()
    .any(|p| path.starts_with(p));
    let name = path.rsplit('/').next().unwrap_or(path);
    in_scope && name != "tests.rs" && !name.ends_with("_tests.rs")
}

/// A file's production part: what comes before its `#[cfg(test)]` module.
fn production(text: &str) -> &str {
    match text.find("\n#[cfg(test)]") {
        Some(at) => &text[..at + 1],
        None => text,
    }
}

/// Each production function of `code` (masked) with where its `fn` is and how many lines
/// it spans, from its `fn` to its closing brace.
fn functions(code: &str) -> Vec<(usize, &str, usize)> {
    let mut out = Vec::new();
    for at in find_word(code, "fn") {
        let rest = &code[at + 2..];
        let name_len = rest.trim_start().find(|c: char| !is_ident(c)).unwrap_or(0);
        let gap = rest.len() - rest.trim_start().len();
        if name_len == 0 || gap == 0 {
            continue; // `fn(` in a type
        }
        let name = &rest[gap..gap + name_len];
        // The body opens at the first `{` outside the signature's brackets; a `;` first
        // is a declaration without one.
        let (mut depth, mut open) = (0i32, None);
        for (i, c) in rest.char_indices() {
            match c {
                '(' | '[' => depth += 1,
                ')' | ']' => depth -= 1,
                ';' if depth == 0 => break,
                '{' if depth == 0 => {
                    open = Some(at + 2 + i);
                    break;
                }
                _ => {}
            }
        }
        let Some(open) = open else { continue };
        let mut braces = 0i32;
        let close = code[open..].char_indices().find_map(|(i, c)| {
            match c {
                '{' => braces += 1,
                '}' => braces -= 1,
                _ => {}
            }
            (braces == 0).then_some(open + i)
        });
        let Some(close) = close else { continue };
        out.push((at, name, code[at..=close].matches('\n').count() + 1));
    }
    out
}

/// Rule `long-fn`: no production function over [`MAX_FN_LINES`] lines.
fn check_long_fn(path: &str, text: &str) -> Vec<Violation> {
    if !is_production(path) {
        return Vec::new();
    }
    let code = mask(production(text)).code;
    functions(&code)
        .into_iter()
        .filter(|&(_, _, lines)| lines > MAX_FN_LINES)
        .map(|(at, name, lines)| {
            let message = format!(
                "`{name}` is {lines} lines (at most {MAX_FN_LINES}): split it where its parts have names"
            );
            violation(path, &code, at, "long-fn", message)
        })
        .collect()
}

/// Rule `long-file`: no production file over [`MAX_FILE_LINES`] lines before its tests.
fn check_long_file(path: &str, text: &str) -> Vec<Violation> {
    if !is_production(path) {
        return Vec::new();
    }
    let lines = production(text).lines().count();
    if lines <= MAX_FILE_LINES {
        return Vec::new();
    }
    let message = format!(
        "{lines} production lines (at most {MAX_FILE_LINES}): split it into modules whose parts have names"
    );
    vec![violation(path, text, 0, "long-file", message)]
}

/// Rule `module-doc`: every Rust file opens with a `//!` line saying what it is for.
fn check_module_doc(path: &str, text: &str) -> Vec<Violation> {
    if text.starts_with("//!") {
        return Vec::new();
    }
    let message = "the first line is not a `//!` comment saying what the file is for".to_string();
    vec![violation(path, text, 0, "module-doc", message)]
}

// ---------------------------------------------------------------------------------------
// The tree

/// Every `.rs` file under `dir`, as paths relative to `root` with `/` separators.
fn rust_files(root: &Path, dir: &Path, out: &mut Vec<String>) {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    for entry in entries {
        let path = entry.expect("a directory entry").path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if path.is_dir() {
            if !(name.starts_with('.') || name == "target" || name == "node_modules") {
                rust_files(root, &path, out);
            }
        } else if name.ends_with(".rs") {
            let relative = path.strip_prefix(root).expect("under the root");
            let parts: Vec<_> = relative.iter().map(|p| p.to_string_lossy()).collect();
            out.push(parts.join("/"));
        }
    }
}

/// Checks `file` against every rule, leaving out the violations `allowed` (rule, files)
/// expects, and reporting a file `allowed` lists that no longer breaks its rule.
fn check_file(path: &str, text: &str, allowed: &[(&'static str, &[&str])]) -> Vec<Violation> {
    let checks: [fn(&str, &str) -> Vec<Violation>; 10] = [
        check_sql,
        check_core_io,
        check_static_state,
        check_api_imports,
        check_db_imports,
        check_live_imports,
        check_placement,
        check_long_fn,
        check_long_file,
        check_module_doc,
    ];
    let mut found: Vec<Violation> = checks.iter().flat_map(|check| check(path, text)).collect();
    for &(rule, files) in allowed {
        if files.contains(&path) {
            let before = found.len();
            found.retain(|v| v.rule != rule);
            if found.len() == before {
                found.push(Violation {
                    path: path.to_string(),
                    line: 1,
                    rule,
                    message: format!(
                        "allowed to break {rule}, but no longer does: take it off the list"
                    ),
                });
            }
        }
    }
    found
}

#[test]
fn the_tree_keeps_its_invariants() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the workspace");
    let mut files = Vec::new();
    for package in PACKAGES {
        rust_files(root, &root.join(package), &mut files);
    }
    files.sort();
    // A walk that found nothing would pass; make sure it saw the tree.
    for known in [
        "core/src/lib.rs",
        "server/src/db/mod.rs",
        "tests/tests/tidy.rs",
    ] {
        assert!(files.iter().any(|f| f == known), "the walk missed {known}");
    }
    let allowed: &[(&'static str, &[&str])] = &[
        ("api-imports", API_IMPORT_ALLOWED_FOR_NOW),
        ("sql", SQL_ALLOWED),
        ("long-fn", LONG_FN_ALLOWED_FOR_NOW),
        ("long-file", LONG_FILE_ALLOWED_FOR_NOW),
    ];
    for (_, list) in allowed {
        for file in *list {
            assert!(
                files.iter().any(|f| f == file),
                "an allow-list names {file}, which is gone"
            );
        }
    }
    let mut found = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(root.join(file)).expect("a readable source file");
        found.extend(check_file(file, &text, allowed));
    }
    let report: Vec<String> = found.iter().map(Violation::to_string).collect();
    assert!(
        report.is_empty(),
        "{} broken:\n{}",
        report.len(),
        report.join("\n")
    );
}

// ---------------------------------------------------------------------------------------
// Each rule, broken once

/// The `file:line [rule]` of each violation.
fn lines(found: &[Violation]) -> Vec<String> {
    found
        .iter()
        .map(|v| format!("{}:{} [{}]", v.path, v.line, v.rule))
        .collect()
}

#[test]
fn sql_outside_db_is_found_in_strings_only() {
    let text = r##"//! Handlers.
// The select loop; SELECT in a comment is not SQL.
fn f() {
    let q = "SELECT id FROM users";
    let r = r#"UPDATE
        users SET name = 'a'"#;
    let ok = "select a field from the list; DELETE /api/v1/fields/{id}";
    let s = "\nPRAGMA integrity_check";
}
"##;
    let found = check_sql("server/src/pages/mod.rs", text);
    assert_eq!(
        lines(&found),
        [
            "server/src/pages/mod.rs:4 [sql]",
            "server/src/pages/mod.rs:5 [sql]",
            "server/src/pages/mod.rs:8 [sql]",
        ]
    );
    assert_eq!(check_sql("bridge/src/spool.rs", text).len(), 3);
    assert!(check_sql("server/src/db/users.rs", text).is_empty());
    assert!(check_sql("tests/tests/upgrade.rs", text).is_empty());
}

#[test]
fn io_in_the_core_is_found_in_code_only() {
    let text = r#"//! The job.
use rand::SeedableRng;
/// Time arrives on the inputs; the core never reads the Instant or a File.
fn f() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let s = "std::fs";
    let now = std::time::Instant::now();
    let r: u8 = rand::random();
    let ok: f64 = rng.random_range(0.0..1.0);
}
"#;
    let found = check_core_io("core/src/job.rs", text);
    assert_eq!(
        lines(&found),
        ["core/src/job.rs:7 [core-io]", "core/src/job.rs:8 [core-io]"]
    );
    assert!(found[0].message.contains("`Instant`"), "{}", found[0]);
    assert!(check_core_io("server/src/live/engine.rs", text).is_empty());
}

#[test]
fn mutable_statics_in_the_server_are_found() {
    let text = r#"//! State.
static NAMES: &[&str] = &["a"];
fn f(x: &'static str) {}
static HITS: std::sync::atomic::AtomicU64 = AtomicU64::new(0);
static CACHE: LazyLock<Mutex<Vec<u8>>> =
    LazyLock::new(Default::default);
static mut COUNT: u32 = 0;
const LIMIT: usize = 3;
thread_local! { static SEEN: Vec<u8> = Vec::new(); }
"#;
    let found = check_static_state("server/src/cache.rs", text);
    assert_eq!(
        lines(&found),
        [
            "server/src/cache.rs:4 [static-state]",
            "server/src/cache.rs:5 [static-state]",
            "server/src/cache.rs:7 [static-state]",
            "server/src/cache.rs:9 [static-state]",
        ]
    );
    assert!(check_static_state("tests/src/lib.rs", text).is_empty());
}

#[test]
fn api_imports_outside_the_api_are_found() {
    let text = r#"//! Pages.
use crate::{auth, db};
use crate::{db::{users, tokens}, api::users::sign_in};
/// Not `crate::api::users` itself, which is a comment.
fn f() { crate::api::jobs::load(); }
use crate::api_client;
"#;
    let found = check_api_imports("server/src/pages/mod.rs", text);
    assert_eq!(
        lines(&found),
        [
            "server/src/pages/mod.rs:3 [api-imports]",
            "server/src/pages/mod.rs:5 [api-imports]",
        ]
    );
    assert!(check_api_imports("server/src/api/jobs.rs", text).is_empty());
    assert!(check_api_imports("server/src/openapi.rs", text).is_empty());
    // The load tool has an `api` module of its own.
    assert!(check_api_imports("bench/src/office.rs", text).is_empty());
}

#[test]
fn the_database_layer_reaching_above_it_is_found() {
    let text = r#"//! Users.
use crate::auth::Role;
use super::Pool;
use crate::{db::now_ms, state::AppState};
/// Not `crate::auth` in a comment.
fn f() { let _ = crate::db::now_ms(); }
#[cfg(test)]
mod tests { use crate::error::AppError; }
"#;
    let found = check_db_imports("server/src/db/users.rs", text);
    assert_eq!(
        lines(&found),
        [
            "server/src/db/users.rs:2 [db-imports]",
            "server/src/db/users.rs:4 [db-imports]",
        ]
    );
    assert!(found[1].message.contains("`crate::state`"), "{}", found[1]);
    assert!(check_db_imports("server/src/auth.rs", text).is_empty());
}

#[test]
fn the_live_side_seeing_the_state_cache_or_fleet_is_found() {
    let text = r#"//! A connection.
use crate::db::log::NewEntry;
use crate::state::AppState;
use crate::{conn, cache};
fn f(p: &crate::office::Placement) {}
/// The `AppState` is not for here.
fn g() {}
"#;
    let found = check_live_imports("server/src/live/connection.rs", text);
    assert_eq!(
        lines(&found),
        [
            "server/src/live/connection.rs:3 [live-imports]",
            "server/src/live/connection.rs:3 [live-imports]",
            "server/src/live/connection.rs:4 [live-imports]",
            "server/src/live/connection.rs:5 [live-imports]",
            "server/src/live/connection.rs:5 [live-imports]",
        ]
    );
    assert!(check_live_imports("server/src/service/jobs.rs", text).is_empty());
}

#[test]
fn the_fleet_named_outside_its_seam_is_found() {
    let text = r#"//! Devices.
use crate::office::{self, RevokeDevice};
use crate::db::fleet::DeviceState;
fn f(state: &AppState) {
    if let crate::office::Placement::Fleet(fleet) = &state.placement {}
    let _ = state.placement.elsewhere();
}
"#;
    let found = check_placement("server/src/api/devices.rs", text);
    assert_eq!(
        lines(&found),
        [
            "server/src/api/devices.rs:5 [placement]",
            "server/src/api/devices.rs:5 [placement]",
        ]
    );
    assert!(check_placement("server/src/office/mod.rs", text).is_empty());
    assert!(check_placement("server/src/lib.rs", text).is_empty());
}

#[test]
fn long_functions_and_files_are_found_in_production_code_only() {
    let body = "    let x = 1;\n".repeat(MAX_FN_LINES - 2);
    let text = format!(
        "//! Long.\nfn short(x: [u8; 2]) -> [u8; 2] {{ x }}\ntype F = fn(&str) -> bool;\n\
         trait T {{ fn declared(&self); }}\nfn long() {{\n{body}    {{ \"}}\" }}\n}}\n\
         fn exactly() {{\n{}}}\n#[cfg(test)]\nmod tests {{ fn long_test() {{\n{body}{body}}} }}\n",
        "    let x = 1;\n".repeat(MAX_FN_LINES - 3),
    );
    let found = check_long_fn("server/src/live/engine.rs", &text);
    assert_eq!(lines(&found), ["server/src/live/engine.rs:5 [long-fn]"]);
    assert!(
        found[0].message.contains("`long` is 121 lines"),
        "{}",
        found[0]
    );
    assert!(check_long_fn("tests/tests/harness.rs", &text).is_empty());
    assert!(check_long_fn("server/src/live/engine/tests.rs", &text).is_empty());
    let file = "//! Big.\n".to_string() + &"fn f() {}\n".repeat(MAX_FILE_LINES);
    let found = check_long_file("core/src/job/machine.rs", &file);
    assert_eq!(lines(&found), ["core/src/job/machine.rs:1 [long-file]"]);
    let tested = "//! Fits.\n".to_string()
        + &"fn f() {}\n".repeat(MAX_FILE_LINES - 1)
        + "#[cfg(test)]\nmod tests {\n"
        + &"fn t() {}\n".repeat(MAX_FILE_LINES)
        + "}\n";
    assert!(check_long_file("core/src/job/machine.rs", &tested).is_empty());
}

#[test]
fn a_file_without_a_module_doc_is_found() {
    let found = check_module_doc("bridge/src/line.rs", "\n//! Too late.\nfn f() {}\n");
    assert_eq!(lines(&found), ["bridge/src/line.rs:1 [module-doc]"]);
    let found = check_module_doc("core/src/lib.rs", "#![warn(missing_docs)]\n//! Core.\n");
    assert_eq!(lines(&found), ["core/src/lib.rs:1 [module-doc]"]);
    assert!(check_module_doc("core/src/units.rs", "//! Units.\n").is_empty());
}

#[test]
fn an_allowed_file_must_still_break_its_rule() {
    let allowed: &[(&'static str, &[&str])] = &[("api-imports", &["server/src/cli.rs"])];
    let breaking = "//! CLI.\nuse crate::api::users;\n";
    assert!(check_file("server/src/cli.rs", breaking, allowed).is_empty());
    let fixed = "//! CLI.\nuse crate::db::users;\n";
    let found = check_file("server/src/cli.rs", fixed, allowed);
    assert_eq!(lines(&found), ["server/src/cli.rs:1 [api-imports]"]);
    assert!(
        found[0].message.contains("take it off the list"),
        "{}",
        found[0]
    );
}

#[test]
fn masking_tells_strings_chars_lifetimes_and_comments_apart() {
    let text = r#"let a = '"'; let b: &'a str = "x // y"; /* c /* d */ e */ let c = '\'';
z"#;
    let masked = mask(text);
    let squeeze = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ");
    assert_eq!(
        squeeze(&masked.code),
        "let a = ; let b: &'a str = ; let c = ; z"
    );
    assert_eq!(masked.code.lines().count(), 2);
    assert_eq!(squeeze(&masked.strings), "x // y");
}

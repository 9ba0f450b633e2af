//! Embeds the studio page (`src/web/`) into the binary: `src/web/index.html` and
//! every file listed in `src/web/assets.txt`, three.js among them from
//! `src/web/node_modules` (installed from the lockfile by `.ci/setup`). A
//! missing file does not fail the build: the daemon then answers `GET /`
//! with 503 naming what is missing and how to install it.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Files under this folder of three.js are served under `/assets/addons/`
/// (the page's import map sends `three/addons/` there).
const ADDONS_PREFIX: &str = "node_modules/three/examples/jsm/";

fn mime(path: &str) -> &'static str {
    match Path::new(path).extension().and_then(|e| e.to_str()) {
        Some("js" | "mjs") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("html") => "text/html; charset=utf-8",
        Some("json") => "application/json",
        Some("png") => "image/png",
        Some("svg") => "image/svg+xml",
        _ => "application/octet-stream",
    }
}

fn url_of(path: &str) -> String {
    match path.strip_prefix(ADDONS_PREFIX) {
        Some(rest) => format!("/assets/addons/{rest}"),
        None => {
            let base = path.rsplit('/').next().unwrap_or(path);
            format!("/assets/{base}")
        }
    }
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    let web = root.join("src/web");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR")).join("studio_assets.rs");
    let list = web.join("assets.txt");
    let index = web.join("index.html");
    println!("cargo:rerun-if-changed={}", list.display());
    println!("cargo:rerun-if-changed={}", index.display());
    println!(
        "cargo:rerun-if-changed={}",
        web.join("node_modules/.package-lock.json").display()
    );
    let mut missing = Vec::new();
    let mut assets = String::new();
    let listed = std::fs::read_to_string(&list).unwrap_or_else(|_| {
        missing.push("src/web/assets.txt".to_string());
        String::new()
    });
    for line in listed.lines().map(str::trim) {
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let file = web.join(line);
        println!("cargo:rerun-if-changed={}", file.display());
        if file.is_file() {
            let _ = writeln!(
                assets,
                "    ({:?}, {:?}, include_bytes!({:?})),",
                url_of(line),
                mime(line),
                file.display().to_string()
            );
        } else {
            missing.push(format!("src/web/{line}"));
        }
    }
    let index_expr = if index.is_file() {
        format!("Some(include_bytes!({:?}))", index.display().to_string())
    } else {
        missing.push("src/web/index.html".to_string());
        "None".to_string()
    };
    for m in &missing {
        println!(
            "cargo:warning=studio page: {m} is missing (run `bash .ci/setup`, which runs `npm ci \
             --prefix src/web`): GET / will answer 503"
        );
    }
    let code = format!(
        "/// (URL, MIME type, bytes) of every embedded asset.\n\
         pub const ASSETS: &[(&str, &str, &[u8])] = &[\n{assets}];\n\
         /// The page itself.\n\
         pub const INDEX: Option<&[u8]> = {index_expr};\n\
         /// Files that were missing at build time.\n\
         pub const MISSING: &[&str] = &{missing:?};\n"
    );
    std::fs::write(&out, code).expect("write studio_assets.rs");
}

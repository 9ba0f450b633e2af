//! The studio page's files, embedded at build time (`src/build.rs`: `src/web/`
//! with three.js from `src/web/node_modules`).

mod embedded {
    include!(concat!(env!("OUT_DIR"), "/studio_assets.rs"));
}

/// The page, or what was missing when the binary was built.
pub fn index() -> Result<&'static [u8], String> {
    match embedded::INDEX {
        Some(page) if embedded::MISSING.is_empty() => Ok(page),
        _ => Err(format!(
            "the studio page was not built into this binary: missing {} (run `bash .ci/setup`, \
             which installs the page's JavaScript with `npm ci --prefix src/web`, then rebuild)",
            embedded::MISSING.join(", ")
        )),
    }
}

/// The asset at `url` (`/assets/...`): its MIME type and bytes.
pub fn asset(url: &str) -> Option<(&'static str, &'static [u8])> {
    embedded::ASSETS
        .iter()
        .find(|(u, _, _)| *u == url)
        .map(|(_, mime, bytes)| (*mime, *bytes))
}

//! Configuration (`config/default.toml`).

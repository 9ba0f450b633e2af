//! Integration tests: bvh.

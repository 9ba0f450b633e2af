//! BVH reading and writing.

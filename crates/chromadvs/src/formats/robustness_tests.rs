//! Truncation and corruption tests over every reader (filled in once readers exist).

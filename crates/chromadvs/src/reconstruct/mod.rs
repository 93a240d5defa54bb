//! Colour reconstruction from events (being written).

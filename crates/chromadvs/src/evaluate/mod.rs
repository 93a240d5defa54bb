//! Reconstruction quality metrics (being written).

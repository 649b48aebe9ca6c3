//! Synthetic scenes (being written).

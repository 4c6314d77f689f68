//! Rendering a prepared graph with a hand-written shader (being written).

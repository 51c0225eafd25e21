//! Training config schema (filled in by the train module).

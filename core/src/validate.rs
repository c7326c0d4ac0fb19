//! Validation of a scenario against the paper's assumptions (placeholder, being written).

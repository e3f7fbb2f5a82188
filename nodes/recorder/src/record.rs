//! The recorder node.

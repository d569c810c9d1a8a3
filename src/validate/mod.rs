//! Validation cases: each returns numbers (error norms against a reference), never just prints.

pub mod analytic;
pub mod cavity;
pub mod dambreak;
pub mod droplet;
pub mod interp;
pub mod linear_drop;

//! Diagnostics CSV: one row per output time.

use crate::backend::Diagnostics;
use std::fmt::Write;

pub const HEADER: &str = "t,dt,step,kinetic_energy,max_speed,max_density_dev,mean_density_dev,particles,wall_crossings";

/// The whole diagnostics table as CSV text.
pub fn diagnostics_table(rows: &[Diagnostics]) -> String {
    let mut s = String::from(HEADER);
    s.push('\n');
    for d in rows {
        let _ = writeln!(
            s,
            "{:.9e},{:.6e},{},{:.9e},{:.6e},{:.6e},{:.6e},{},{}",
            d.t,
            d.dt,
            d.step,
            d.kinetic_energy,
            d.max_speed,
            d.max_density_dev,
            d.mean_density_dev,
            d.particles,
            d.wall_crossings
        );
    }
    s
}

/// A generic table with a header line.
pub fn table(header: &[&str], rows: &[Vec<f64>]) -> String {
    let mut s = header.join(",");
    s.push('\n');
    for r in rows {
        let line: Vec<String> = r.iter().map(|x| format!("{x:.7e}")).collect();
        s.push_str(&line.join(","));
        s.push('\n');
    }
    s
}

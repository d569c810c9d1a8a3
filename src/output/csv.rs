//! Diagnostics CSV: one row per output time.

use crate::backend::Diagnostics;
use std::fmt::Write;

pub const HEADER: &str = "t,dt,step,kinetic_energy,max_speed,max_density_dev,mean_density_dev,particles,wall_crossings,min_neighbours,max_neighbours,wall_s";

/// The whole diagnostics table as CSV text.
pub fn diagnostics_table(rows: &[Diagnostics]) -> String {
    let mut s = String::from(HEADER);
    s.push('\n');
    for d in rows {
        let _ = writeln!(
            s,
            "{:.9e},{:.6e},{},{:.9e},{:.6e},{:.6e},{:.6e},{},{},{},{},{:.3}",
            d.t,
            d.dt,
            d.step,
            d.kinetic_energy,
            d.max_speed,
            d.max_density_dev,
            d.mean_density_dev,
            d.particles,
            d.wall_crossings,
            d.neighbours_min.count,
            d.neighbours_max.count,
            d.wall_s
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

/// Parse a diagnostics table written by [`diagnostics_table`] (rows that do not parse are skipped).
pub fn parse_diagnostics(text: &str) -> Vec<Diagnostics> {
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            // 9 columns: before the neighbour counts; 11: before wall_s
            if f.len() != 9 && f.len() != 11 && f.len() != 12 {
                return None;
            }
            let count = |k: usize| -> Option<u32> { f.get(k).map_or(Some(0), |s| s.parse().ok()) };
            Some(Diagnostics {
                t: f[0].parse().ok()?,
                dt: f[1].parse().ok()?,
                step: f[2].parse().ok()?,
                kinetic_energy: f[3].parse().ok()?,
                max_speed: f[4].parse().ok()?,
                max_density_dev: f[5].parse().ok()?,
                mean_density_dev: f[6].parse().ok()?,
                particles: f[7].parse().ok()?,
                wall_crossings: f[8].parse().ok()?,
                non_finite: 0,
                max_compression: f[5].parse().ok()?, // not in the table: |dev| bounds it
                neighbours_min: crate::backend::NeighbourExtreme { count: count(9)?, ..Default::default() },
                neighbours_max: crate::backend::NeighbourExtreme { count: count(10)?, ..Default::default() },
                wall_s: f.get(11).map_or(Some(0.0), |s| s.parse().ok())?,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagnostics_round_trip_with_the_wall_clock_and_read_older_tables() {
        let d = Diagnostics {
            t: 0.5,
            step: 1200,
            kinetic_energy: 3.25e-2,
            particles: 4096,
            wall_s: 12.345,
            ..Default::default()
        };
        let back = parse_diagnostics(&diagnostics_table(&[d]));
        assert_eq!(back.len(), 1);
        assert_eq!((back[0].t, back[0].step, back[0].particles), (0.5, 1200, 4096));
        assert!((back[0].kinetic_energy - 3.25e-2).abs() < 1e-12 && (back[0].wall_s - 12.345).abs() < 1e-9);
        // a table written before the wall_s column (11 columns) reads with wall_s = 0
        let old = "h\n5.0e-1,1.0e-4,1200,3.25e-2,1.0e0,1.0e-2,1.0e-3,4096,0,44,46\n";
        let o = parse_diagnostics(old);
        assert_eq!((o.len(), o[0].step, o[0].neighbours_min.count, o[0].wall_s), (1, 1200, 44, 0.0));
    }
}

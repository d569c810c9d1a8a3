//! Slab decomposition along one axis: which rank owns a coordinate, the initial split (equal
//! particle counts) and the load balance (equal measured step times). Pure functions, the same on
//! every rank, so all ranks agree on the slabs without communicating them.

/// Slabs `[bounds[r], bounds[r + 1])` along `axis`; the first and last bounds are the box walls
/// (coordinates outside count to the first and last slab).
#[derive(Clone, Debug, PartialEq)]
pub struct Slabs {
    pub axis: usize,
    pub bounds: Vec<f64>,
    /// The decomposed axis is periodic: the first and last ranks are neighbours.
    pub periodic: bool,
}

impl Slabs {
    pub fn ranks(&self) -> usize {
        self.bounds.len() - 1
    }
    /// The rank owning coordinate `x` along the axis.
    pub fn owner(&self, x: f64) -> usize {
        let n = self.ranks();
        self.bounds[1..n].partition_point(|b| *b <= x)
    }
    pub fn width(&self, r: usize) -> f64 {
        self.bounds[r + 1] - self.bounds[r]
    }
    /// (left, right) neighbour ranks of `r` (None at a wall; the ring on a periodic axis).
    pub fn neighbours(&self, r: usize) -> (Option<usize>, Option<usize>) {
        let n = self.ranks();
        if n == 1 {
            return (None, None);
        }
        let left = if r > 0 {
            Some(r - 1)
        } else if self.periodic {
            Some(n - 1)
        } else {
            None
        };
        let right = if r + 1 < n {
            Some(r + 1)
        } else if self.periodic {
            Some(0)
        } else {
            None
        };
        (left, right)
    }
    /// The narrowest slab (rank, width).
    pub fn narrowest(&self) -> (usize, f64) {
        (0..self.ranks()).map(|r| (r, self.width(r))).fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a })
    }
}

/// The axis to decompose: the longest side of the box (the lowest index among equals).
pub fn longest_axis(size: &[f64]) -> usize {
    let mut best = 0;
    for (k, s) in size.iter().enumerate() {
        if *s > size[best] {
            best = k;
        }
    }
    best
}

/// Initial bounds in `[lo, hi]` giving each of `ranks` slabs an equal share of `coords`
/// (each interior bound midway between the neighbouring sorted coordinates).
pub fn initial_bounds(coords: &[f32], ranks: usize, lo: f64, hi: f64) -> Vec<f64> {
    let mut c: Vec<f32> = coords.iter().copied().filter(|v| v.is_finite()).collect();
    c.sort_by(f32::total_cmp);
    let n = c.len();
    let mut b = vec![lo];
    for r in 1..ranks {
        let k = r * n / ranks;
        let v = if n == 0 {
            lo + (hi - lo) * r as f64 / ranks as f64
        } else if k == 0 {
            c[0] as f64
        } else {
            0.5 * (c[k - 1] as f64 + c[k.min(n - 1)] as f64)
        };
        b.push(v);
    }
    b.push(hi);
    b
}

/// Load balance: new bounds that would equalise the measured compute `times` of the slabs, the
/// cost per unit length taken as uniform inside each slab, moved half way from the old bounds
/// (damping against timer noise) and kept at least `min_width` wide. None when the imbalance
/// (slowest / mean) is below `tolerance` or the constraint cannot be met.
pub fn rebalance(bounds: &[f64], times: &[f64], min_width: f64, tolerance: f64) -> Option<Vec<f64>> {
    let n = times.len();
    if n < 2 || bounds.len() != n + 1 || times.iter().any(|t| !(*t > 0.0)) {
        return None;
    }
    let total: f64 = times.iter().sum();
    let mean = total / n as f64;
    let slowest = times.iter().cloned().fold(0.0, f64::max);
    if slowest / mean < tolerance {
        return None;
    }
    // cumulative cost at each old bound; cut where it crosses r * mean
    let mut cum = vec![0.0];
    for t in times {
        cum.push(cum.last().unwrap() + t);
    }
    let mut new = bounds.to_vec();
    for (r, nb) in new.iter_mut().enumerate().take(n).skip(1) {
        let target = r as f64 * mean;
        let s = (0..n).find(|&s| cum[s + 1] >= target).unwrap_or(n - 1);
        let frac = ((target - cum[s]) / times[s]).clamp(0.0, 1.0);
        let ideal = bounds[s] + frac * (bounds[s + 1] - bounds[s]);
        *nb = bounds[r] + 0.5 * (ideal - bounds[r]);
    }
    // enforce the minimum width, forwards then backwards
    for r in 1..n {
        new[r] = new[r].max(new[r - 1] + min_width);
    }
    for r in (1..n).rev() {
        new[r] = new[r].min(new[r + 1] - min_width);
    }
    if (0..n).any(|r| new[r + 1] - new[r] < min_width * (1.0 - 1e-9)) {
        return None;
    }
    Some(new)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn owner_and_neighbours() {
        let s = Slabs { axis: 0, bounds: vec![0.0, 0.3, 0.7, 1.0], periodic: false };
        assert_eq!((s.owner(-0.1), s.owner(0.0), s.owner(0.3), s.owner(0.69), s.owner(1.5)), (0, 0, 1, 1, 2));
        assert_eq!(s.neighbours(0), (None, Some(1)));
        assert_eq!(s.neighbours(2), (Some(1), None));
        let p = Slabs { periodic: true, ..s };
        assert_eq!(p.neighbours(0), (Some(2), Some(1)));
        assert_eq!(p.neighbours(2), (Some(1), Some(0)));
    }

    #[test]
    fn initial_split_is_even() {
        let c: Vec<f32> = (0..100).map(|i| (i as f32 + 0.5) / 100.0).collect();
        let b = initial_bounds(&c, 4, 0.0, 1.0);
        assert_eq!(b.len(), 5);
        for (r, want) in [0.25, 0.5, 0.75].iter().enumerate() {
            assert!((b[r + 1] - want).abs() < 1e-6, "{b:?}");
        }
        assert_eq!(longest_axis(&[1.0, 2.0, 2.0]), 1);
    }

    #[test]
    fn rebalance_moves_towards_equal_times() {
        // slab 0 twice as slow per length: the bound moves left, half way to the ideal 1/3
        let b = rebalance(&[0.0, 0.5, 1.0], &[2.0, 1.0], 0.1, 1.05).unwrap();
        assert!((b[1] - (0.5 + 0.5 * (0.375 - 0.5))).abs() < 1e-12, "{b:?}");
        assert!(rebalance(&[0.0, 0.5, 1.0], &[1.0, 1.01], 0.1, 1.05).is_none());
        // the minimum width wins over the ideal cut
        let b = rebalance(&[0.0, 0.5, 1.0], &[100.0, 1.0], 0.45, 1.05).unwrap();
        assert!((b[1] - 0.45).abs() < 1e-12, "{b:?}");
    }
}

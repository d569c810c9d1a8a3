//! Refit the deformation history of a droplet validation run (`droplet_history_sigma*.csv`:
//! t, t/T_Lamb, D) with the validation's damped-cosine fit from several start times, and print
//! the period against the viscous mode's for each: how much the measured period depends on the
//! fit window. `cargo run --release --example droplet_refit -- FILE [T_VISC]` (T_VISC in s,
//! default the sigma = 1 case's 0.2248).

use sphgpu::validate::droplet::fit_damped;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        eprintln!("usage: droplet_refit FILE [T_VISC]");
        std::process::exit(2);
    };
    let t_visc: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.224_804_41);
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| {
        eprintln!("error: {path}: {e}");
        std::process::exit(1)
    });
    let (mut t, mut tl, mut d) = (Vec::new(), Vec::new(), Vec::new());
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line.split(',').filter_map(|c| c.trim().parse().ok()).collect();
        if v.len() == 3 {
            t.push(v[0]);
            tl.push(v[1]);
            d.push(v[2]);
        }
    }
    // T_Lamb from the second column: t / (t / T_Lamb)
    let Some(k) = tl.iter().position(|&x| x > 0.0) else {
        eprintln!("error: {path}: no samples after t = 0");
        std::process::exit(1)
    };
    let t_lamb = t[k] / tl[k];
    print!("{path}:");
    for start in [0.25, 0.5, 0.75, 1.0] {
        match fit_damped(&t, &d, start * t_lamb, 2.0 * std::f64::consts::PI / t_lamb) {
            Some((p, g)) => print!("  from {start} T_Lamb: {:+.1}% (decay {g:.2}/s)", 100.0 * (p / t_visc - 1.0)),
            None => print!("  from {start} T_Lamb: no fit"),
        }
    }
    println!();
}

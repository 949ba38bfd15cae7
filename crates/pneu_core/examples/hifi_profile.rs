#![allow(clippy::unwrap_used, clippy::indexing_slicing)]
//! Side-by-side timing of a 10 s closed-loop `sine` (metrics only) on the lumped and the
//! high-fidelity plant, alternated in one process, with the substeps per period.
//!
//! `cargo run --release -p pneu_core --example hifi_profile -- [rounds] [lumped|hifi|both]`
//! (`perf record` on `hifi` gives the high-fidelity run's profile alone).

use pneu_core::*;
use std::time::Instant;

fn spec(plant: PlantKind) -> RunSpec {
    let mut s = RunSpec::new(Reference::sine());
    s.plant = plant;
    s.record = false;
    s
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rounds: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(20);
    let which = args.get(2).map(String::as_str).unwrap_or("both");
    let kinds: Vec<(&str, PlantKind)> = [
        ("lumped", PlantKind::Lumped),
        ("hifi", PlantKind::HighFidelity),
    ]
    .into_iter()
    .filter(|(n, _)| which == "both" || which == *n)
    .collect();
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); kinds.len()];
    let mut substeps = vec![0u64; kinds.len()];
    for _ in 0..rounds {
        for (i, (_, kind)) in kinds.iter().enumerate() {
            let s = spec(*kind);
            let t0 = Instant::now();
            let r = simulate(&s).unwrap();
            times[i].push(t0.elapsed().as_secs_f64());
            substeps[i] = r.warnings.total_substeps;
            std::hint::black_box(r.metrics);
        }
    }
    let mut medians = Vec::new();
    for (i, (name, _)) in kinds.iter().enumerate() {
        let t = &mut times[i];
        t.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let med = t[t.len() / 2];
        medians.push(med);
        println!(
            "{name}: median {:.2} ms (min {:.2}, max {:.2}) over {} runs, {} substeps ({:.2} per period)",
            med * 1e3,
            t[0] * 1e3,
            t[t.len() - 1] * 1e3,
            t.len(),
            substeps[i],
            substeps[i] as f64 / 1e4
        );
    }
    if medians.len() == 2 {
        println!("hifi / lumped: {:.2}", medians[1] / medians[0]);
    }
}

#![allow(clippy::indexing_slicing)]
//! Prints the metrics (docs/scenarios.md) of the three references and both controllers.
//! `cargo run --release --example metrics [field=value ...]` overrides gains.
use pneu_core::*;

fn main() -> Result<(), PneuError> {
    let overrides: Vec<(String, f64)> = std::env::args()
        .skip(1)
        .filter_map(|a| {
            let (k, v) = a.split_once('=')?;
            Some((k.to_string(), v.parse().ok()?))
        })
        .collect();
    let gains = DscGains::with_overrides(
        DscGains::default(),
        overrides.iter().map(|(k, v)| (k.as_str(), *v)),
    )?;
    for (name, r) in [
        ("sine", Reference::sine()),
        ("smooth-square", Reference::smooth_square()),
        ("periodic-4s", Reference::Periodic4s),
    ] {
        for kind in [ControllerKind::Dsc, ControllerKind::NoLineCompensation] {
            let mut spec = RunSpec::new(r.clone()).with_controller(kind);
            spec.gains = gains.into();
            spec.record = false;
            match simulate(&spec) {
                Ok(res) => {
                    let m = res.metrics;
                    println!(
                        "{name:14} {:22} max {:7.3} mm steady {:7.3} mm rms {:6.3} mm sat {:5.3} obs {:8.0} Pa",
                        kind.name(),
                        m.max_abs_error * 1e3,
                        m.steady_error.unwrap_or(f64::NAN) * 1e3,
                        m.rms_error * 1e3,
                        m.valve_saturation,
                        m.observer_error.unwrap_or(f64::NAN)
                    );
                }
                Err(e) => println!("{name:14} {:22} error: {e}", kind.name()),
            }
        }
    }
    Ok(())
}

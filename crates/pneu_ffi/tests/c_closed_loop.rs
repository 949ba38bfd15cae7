//! The C API from C and C++: `examples/c/closed_loop.c` compiled with the system `cc`
//! against the static library of this build and the committed header runs the paper's
//! 10 s `sine` closed loop; its trace equals the same loop run through `pneu_core` directly,
//! bit for bit, with and without a checkpoint halfway (save, free, new, restore), for both
//! controller kinds. `examples/c/embed.cpp` is compiled as C++17 and run.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use pneu_core::scenario::OBSERVER_INIT;
use pneu_core::*;
use std::path::{Path, PathBuf};
use std::process::Command;

const DT: f64 = 1e-3;
const STEPS: usize = 10_000;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The static library cargo built for this test's profile, in the same rustc invocation
/// as the rlib this test links: the test binary sits in `<target>/<profile>/deps/`, and so
/// does `libpneu_ffi.a` (cargo builds the lib target with all its crate types before its
/// tests; `cargo build` also copies it up to `<target>/<profile>/`, `cargo test` does not
/// always).
fn static_lib() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let deps = exe.parent().unwrap();
    let lib = deps.join("libpneu_ffi.a");
    assert!(lib.exists(), "{} not found", lib.display());
    lib
}

/// Compiles `src` with `compiler` (`cc` or `c++`) and `std` into the test's scratch dir.
fn build(compiler: &str, std: &str, src: &str, name: &str) -> PathBuf {
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let status = Command::new(compiler)
        .arg(format!("-std={std}"))
        .args(["-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I"])
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("include"))
        .arg(repo().join(src))
        .arg(static_lib())
        .args(["-lpthread", "-ldl", "-lm", "-o"])
        .arg(&out)
        .status()
        .unwrap_or_else(|e| panic!("cannot run the system `{compiler}`: {e}"));
    assert!(status.success(), "{compiler} {src} failed");
    out
}

fn closed_loop() -> PathBuf {
    static BUILT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BUILT
        .get_or_init(|| build("cc", "c11", "examples/c/closed_loop.c", "closed_loop"))
        .clone()
}

/// Runs the C loop and returns its trace as bit patterns `(k, u, x, p_v)`.
fn c_trace(args: &[&str], name: &str) -> Vec<[u64; 4]> {
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let out = Command::new(closed_loop())
        .args(args)
        .arg("--trace")
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "closed_loop {args:?}: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::read_to_string(&path)
        .unwrap()
        .lines()
        .map(|line| {
            let f: Vec<&str> = line.split(' ').collect();
            assert_eq!(f.len(), 4, "{line}");
            let num = |s: &str| s.parse::<f64>().unwrap().to_bits();
            [f[0].parse().unwrap(), num(f[1]), num(f[2]), num(f[3])]
        })
        .collect()
}

/// The same loop through `pneu_core`: defaults, the plant at `(x, v, p_a, p_l) =
/// (-0.0625, 0, 2.807e5, 2.807e5)`, the reference of `Reference::sine()`.
fn rust_trace(kind: ControllerKind) -> Vec<[u64; 4]> {
    let params = PlantParams::default();
    let ctrl = Controller::new(params, Gains::default_for(kind), kind, DT).unwrap();
    let plant = LumpedPlant::new(params, Integrator::default()).unwrap();
    let mut cs = ctrl.initial_state(OBSERVER_INIT).unwrap();
    let mut ps = PlantState {
        t: 0.0,
        x: -0.0625,
        v: 0.0,
        p_a: 2.807e5,
        p_l: 2.807e5,
    };
    let reference = Reference::sine();
    (0..STEPS)
        .map(|k| {
            let r = reference.at(k, DT);
            let m = plant.measure(&mut ps);
            let (p_v, p_a) = match ctrl.measured_pressure() {
                MeasuredPressure::ValvePort => (m.p_v, f64::NAN),
                MeasuredPressure::Chamber => (f64::NAN, ps.p_a),
            };
            let input = ControllerInput {
                x: m.x,
                p_v,
                p_a,
                x_d: r.x,
                dx_d: r.dx,
                ddx_d: r.ddx,
            };
            let u = ctrl.step(&mut cs, &input);
            plant.step(&mut ps, u, DT).unwrap();
            let m = plant.measure(&mut ps);
            [k as u64, u.to_bits(), m.x.to_bits(), m.p_v.to_bits()]
        })
        .collect()
}

fn assert_same(c: &[[u64; 4]], rust: &[[u64; 4]], what: &str) {
    assert_eq!(c.len(), STEPS, "{what}: length");
    if let Some(k) = (0..STEPS).find(|&k| c[k] != rust[k]) {
        panic!(
            "{what}: first difference at step {k}: C {:?} vs Rust {:?}",
            c[k].map(f64::from_bits),
            rust[k].map(f64::from_bits)
        );
    }
}

#[test]
fn c_loop_equals_the_core_bit_for_bit() {
    let rust = rust_trace(ControllerKind::Dsc);
    assert_same(&c_trace(&["--controller", "dsc"], "dsc.txt"), &rust, "dsc");
    // Save, free, new (from a new config), restore at the halfway point.
    let args = ["--controller", "dsc", "--checkpoint", "5000"];
    let resumed = c_trace(&args, "dsc_checkpoint.txt");
    assert_same(&resumed, &rust, "dsc resumed from a checkpoint at 5 s");
}

#[test]
fn the_c_host_runs_the_default_controller_by_default() {
    // No --controller: the config's default, the core's default kind (line-preview).
    assert_eq!(ControllerKind::DEFAULT, ControllerKind::LinePreview);
    let rust = rust_trace(ControllerKind::DEFAULT);
    assert_same(&c_trace(&[], "default.txt"), &rust, "default controller");
}

#[test]
fn c_loop_of_the_comparison_controller_equals_the_core() {
    let rust = rust_trace(ControllerKind::NoLineCompensation);
    let args = ["--controller", "no-line-compensation"];
    assert_same(&c_trace(&args, "nlc.txt"), &rust, "no-line-compensation");
    let args = [
        "--controller",
        "no-line-compensation",
        "--checkpoint",
        "4321",
    ];
    assert_same(&c_trace(&args, "nlc_checkpoint.txt"), &rust, "resumed");
}

#[test]
fn the_latency_mode_runs() {
    let out = Command::new(closed_loop())
        .args(["--bench", "free", "--steps", "20000"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("pneu_controller_step") && text.contains("p99.9"),
        "{text}"
    );
}

#[test]
fn the_header_compiles_as_cpp17_and_the_cpp_example_runs() {
    let exe = build("c++", "c++17", "examples/c/embed.cpp", "embed");
    let out = Command::new(exe).output().unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

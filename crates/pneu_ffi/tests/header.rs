//! The committed header `include/pneumri.h` is what cbindgen generates from the code now.
//!
//! Needs the `cbindgen` CLI (`cargo install cbindgen --locked`); without it the test says
//! so and passes, unless `PNEU_REQUIRE_CBINDGEN=1` (CI) makes a missing cbindgen a failure.
//! `CBINDGEN` names another binary than `cbindgen` on the PATH.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::process::Command;

/// The cbindgen release the committed header was generated with (others may format it
/// differently).
const PINNED: &str = "0.29.4";

const REGENERATE: &str =
    "cd crates/pneu_ffi && cbindgen --config cbindgen.toml --crate pneu_ffi --output include/pneumri.h";

#[test]
fn committed_header_matches_cbindgen() {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let fresh = Path::new(env!("CARGO_TARGET_TMPDIR")).join("pneumri.h");
    let cbindgen = std::env::var_os("CBINDGEN").unwrap_or_else(|| "cbindgen".into());
    let run = Command::new(&cbindgen)
        .current_dir(crate_dir)
        .args([
            "--config",
            "cbindgen.toml",
            "--crate",
            "pneu_ffi",
            "--quiet",
            "--output",
        ])
        .arg(&fresh)
        .output();
    let out = match run {
        Ok(out) => out,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let msg = "cbindgen is not installed (cargo install cbindgen --locked): the committed header was NOT checked";
            assert!(
                std::env::var_os("PNEU_REQUIRE_CBINDGEN").is_none_or(|v| v != "1"),
                "{msg}, and PNEU_REQUIRE_CBINDGEN=1 requires it"
            );
            eprintln!("SKIPPED committed_header_matches_cbindgen: {msg}");
            return;
        }
        Err(e) => panic!("cannot run cbindgen: {e}"),
    };
    assert!(
        out.status.success(),
        "cbindgen failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let committed = std::fs::read_to_string(crate_dir.join("include/pneumri.h")).unwrap();
    let generated = std::fs::read_to_string(&fresh).unwrap();
    if committed != generated {
        let line = committed
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .map_or(
                committed.lines().count().min(generated.lines().count()),
                |i| i,
            )
            + 1;
        let version = Command::new(&cbindgen).arg("--version").output();
        let version = version.map_or(String::new(), |o| {
            String::from_utf8_lossy(&o.stdout).trim().to_owned()
        });
        panic!(
            "include/pneumri.h is stale (first difference at line {line}); regenerate it with cbindgen {PINNED} (this is {version}): {REGENERATE}"
        );
    }
}

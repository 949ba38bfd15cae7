#!/usr/bin/env bash
# Installs pneumri with its test dependencies (the exact versions of constraints/ci.txt) and
# runs every check: format and lint of both languages, the Rust core's tests in the
# optimised profile and again with debug assertions and overflow checks, clippy, the type
# stub of the extension against the built module, then the Python suite (which includes
# the SciPy reference solutions). The optimised profile serves cargo test and the wheel,
# so the heavy crates build once for it.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --disable-pip-version-check -e ".[test]" -c constraints/ci.txt
rustup component add rustfmt clippy >/dev/null 2>&1 || true
cargo fmt --all --check
cargo test --release -p pneu_core
# debug_assert!s and integer overflow checks on, optimised (profile `checked`, Cargo.toml).
cargo test --profile checked -p pneu_core --lib --tests
# The core denies unwrap/expect/panic and unchecked indexing (crates/pneu_core/Cargo.toml).
cargo clippy --release -p pneu_core -p pneu_py --all-targets -- -D warnings
python3 -m ruff check python tests benches examples
python3 -m ruff format --check python tests benches examples
# The hand-written stub python/pneumri/_core.pyi must match the built extension.
python3 -m mypy.stubtest pneumri._core
python3 -m pytest -q

#!/usr/bin/env bash
# The whole test suite, as CI runs it (.ci/run calls this). Tests run optimised
# ([profile.test] opt-level = 3 in Cargo.toml): they push tens of thousands of seeded random
# cases through the geometry.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --all-targets "$@"
cargo test --workspace --doc "$@"

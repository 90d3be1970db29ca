#!/usr/bin/env bash
# The whole test suite, as CI runs it (.ci/run calls this). Tests run optimised
# ([profile.test] opt-level = 3 in Cargo.toml): they push tens of thousands of seeded random
# cases through the geometry.
#
# The suite includes training (the `train` feature, on libtorch): scripts/libtorch.sh fetches
# CPU libtorch from PyPI into .libtorch/ once and exports LIBTORCH and LD_LIBRARY_PATH. The
# planner and the service themselves build and run without it (checked last).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/libtorch.sh
cargo test --workspace --all-targets --features prophet/train "$@"
# The same features (and so the same compiled dependencies) as above: the doc tests add no second
# build of the dependency tree to the target folder.
cargo test --workspace --doc --features prophet/train "$@"
# The planner and the service without libtorch, in the test profile: only the crates whose
# features change are compiled again.
cargo build -p prophet --bins --profile test "$@"

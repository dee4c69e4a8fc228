#!/bin/sh
# The 45-rule tuner in fuzzylite's C++ engine beside this crate, same inputs.
#
# Usage, from the repository root (not part of CI; fuzzylite is GPL-3 /
# proprietary and is built outside the repository, in WORK):
#
#     crates/fuzzy/scripts/fuzzylite_side_by_side.sh FUZZYLITE_SOURCE_DIR [WORK]
#
# FUZZYLITE_SOURCE_DIR holds fuzzylite's `src/` and `fuzzylite/` (a checkout of
# github.com/fuzzylite/fuzzylite). Compiles its sources with g++ -O2, exports
# configs/fuzzy_tuner.toml to FLL with `cargo xtask fuzzy export`, and runs
# the C++ driver (scripts/fuzzylite_tuner_bench.cpp) and this crate's
# `tuner_min_time` example alternately, twice each. Exits non-zero on any
# failure.
set -eu
FL=${1:?usage: $0 FUZZYLITE_SOURCE_DIR [WORK]}
WORK=${2:-/tmp/fuzzylite-side-by-side}
mkdir -p "$WORK/obj"
for f in $(cd "$FL" && find src -name '*.cpp' ! -name main.cpp); do
  o="$WORK/obj/$(echo "$f" | tr / _ | sed 's/\.cpp$/.o/')"
  [ -f "$o" ] || g++ -O2 -std=c++11 -DNDEBUG -I"$FL" -c "$FL/$f" -o "$o"
done
g++ -O2 -std=c++11 -DNDEBUG -I"$FL" crates/fuzzy/scripts/fuzzylite_tuner_bench.cpp \
  "$WORK"/obj/*.o -o "$WORK/bench"
cargo xtask fuzzy export --system configs/fuzzy_tuner.toml --format fll --output "$WORK/tuner.fll"
cargo build --profile bench -p fuzzy --example tuner_min_time
for _ in 1 2; do
  target/release/examples/tuner_min_time
  "$WORK/bench" "$WORK/tuner.fll" 1000
done

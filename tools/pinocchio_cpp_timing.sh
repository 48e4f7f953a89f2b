#!/usr/bin/env bash
# Compile tools/pinocchio_timing.cpp against the `pin` wheel and write
# fixtures/reference/pinocchio_cpp_timing.json.  Needs g++ and
#   python3 -m venv /tmp/pinvenv && /tmp/pinvenv/bin/pip install pin example-robot-data cmeel-eigen
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
VENV="${PIN_VENV:-/tmp/pinvenv}"
P="$(echo "$VENV"/lib/python3*/site-packages/cmeel.prefix)"
FLAGS="-O3 -DNDEBUG -std=c++17"
# compile definitions exported by the wheel's pinocchio CMake config (pinocchioTargets.cmake)
DEFS="-DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12 -DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION -DPINOCCHIO_WITH_URDFDOM -DPINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3 -DPINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0 -DPINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0"
BIN="${TMPDIR:-/tmp}/pinocchio_timing"
g++ $FLAGS $DEFS -I"$P/include" -I"$P/include/eigen3" -I"$P/include/urdfdom_headers" "$ROOT/tools/pinocchio_timing.cpp" -o "$BIN" \
  -L"$P/lib" -lpinocchio_parsers -lpinocchio_default -lurdfdom_model -Wl,-rpath,"$P/lib"
RAW="$(LD_LIBRARY_PATH="$P/lib" "$BIN" sea_arm "$ROOT/fixtures/urdf/sea_arm.urdf" ur5 "$ROOT/fixtures/urdf/ur5.urdf")"
PINV="$("$VENV/bin/python" -c 'import pinocchio; print(pinocchio.__version__)')"
CPU="$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')"
cat > "$ROOT/fixtures/reference/pinocchio_cpp_timing.json" <<JSON
{
  "generator": "tools/pinocchio_cpp_timing.sh (tools/pinocchio_timing.cpp)",
  "pinocchio_version": "$PINV",
  "compiler": "$(g++ --version | head -1)",
  "flags": "$FLAGS",
  "cpu": "$CPU",
  "method": "median over 201 batches of the mean thread-CPU time (CLOCK_THREAD_CPUTIME_ID) per call; inputs seeded (mt19937 seed 7); Rust counterpart: cargo run --release -p sea-mpc --example timing",
  "load_average": "$(cut -d" " -f1-3 /proc/loadavg)",
  "results": $RAW
}
JSON
cat "$ROOT/fixtures/reference/pinocchio_cpp_timing.json"

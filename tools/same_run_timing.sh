#!/usr/bin/env bash
# RNEA and CRBA: native Pinocchio (C++, the `pin` wheel) and sea-mpc (criterion) timed in the
# SAME run, alternating C++ / Rust twice, with the load average recorded around every
# measurement. Writes fixtures/reference/same_run_timing.json.
#
#   tools/same_run_timing.sh          (needs g++ and the venv of tools/pinocchio_cpp_timing.sh)
#   SAME_RUN_OUT=/tmp/x.json tools/same_run_timing.sh   (write the JSON elsewhere, e.g. for a run
#                                                        under load that should not replace the fixture)
#
# Both sides report wall-clock medians (criterion: median of its samples; C++: median of 201
# batches of 2000 calls, std::chrono::steady_clock); the C++ side also reports thread-CPU
# medians. Inputs are the same seeded random (q, v, a) on both sides' own generators.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
VENV="${PIN_VENV:-/tmp/pinvenv}"
P="$(echo "$VENV"/lib/python3*/site-packages/cmeel.prefix)"
FLAGS="-O3 -DNDEBUG -std=c++17"
DEFS="-DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12 -DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION -DPINOCCHIO_WITH_URDFDOM -DPINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3 -DPINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0 -DPINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0"
BIN="${TMPDIR:-/tmp}/pinocchio_timing"
if [ ! -x "$BIN" ] || [ "$ROOT/tools/pinocchio_timing.cpp" -nt "$BIN" ]; then
  g++ $FLAGS $DEFS -I"$P/include" -I"$P/include/eigen3" -I"$P/include/urdfdom_headers" \
    "$ROOT/tools/pinocchio_timing.cpp" -o "$BIN" \
    -L"$P/lib" -lpinocchio_parsers -lpinocchio_default -lurdfdom_model -Wl,-rpath,"$P/lib"
fi
cd "$ROOT"
cargo bench -p sea-mpc --bench dynamics --no-run >/dev/null 2>&1
cargo build --release -p sea-mpc --example timing >/dev/null 2>&1
OUT="$(mktemp -d)"
load() { cut -d" " -f1-3 /proc/loadavg; }
for round in 1 2; do
  L0="$(load)"; T0="$(date -u +%H:%M:%S)"
  LD_LIBRARY_PATH="$P/lib" "$BIN" sea_arm fixtures/urdf/sea_arm.urdf ur5 fixtures/urdf/ur5.urdf \
    > "$OUT/cpp_$round.json"
  L1="$(load)"; T1="$(date -u +%H:%M:%S)"
  cargo bench -p sea-mpc --bench dynamics -- '^(sea_arm|ur5)/(rnea|crba)$' \
    --warm-up-time 1 --measurement-time 5 > "$OUT/criterion_$round.txt" 2>&1
  L2="$(load)"; T2="$(date -u +%H:%M:%S)"
  # Rust thread-CPU timing, same method as the C++ (examples/timing.rs)
  cargo run --release -q -p sea-mpc --example timing > "$OUT/rust_cpu_$round.json" 2>/dev/null
  L3="$(load)"
  for b in sea_arm_rnea sea_arm_crba ur5_rnea ur5_crba; do
    python3 -c "import json,sys; print(json.load(open('target/criterion/$b/new/estimates.json'))['median']['point_estimate'])" \
      > "$OUT/rust_${round}_$b.txt"
  done
  printf '%s\n%s\n%s\n%s\n%s\n%s\n%s\n' "$T0" "$L0" "$T1" "$L1" "$T2" "$L2" "$L3" > "$OUT/load_$round.txt"
done
python3 - "$OUT" "${SAME_RUN_OUT:-$ROOT/fixtures/reference/same_run_timing.json}" <<'PY'
import json, sys, os
out, dst = sys.argv[1], sys.argv[2]
rounds = []
for r in (1, 2):
    cpp = json.load(open(f"{out}/cpp_{r}.json"))
    t0, l0, t1, l1, t2, l2, l3 = open(f"{out}/load_{r}.txt").read().split("\n")[:7]
    rcpu = json.load(open(f"{out}/rust_cpu_{r}.json"))
    rust = {b: float(open(f"{out}/rust_{r}_{b}.txt").read())
            for b in ("sea_arm_rnea", "sea_arm_crba", "ur5_rnea", "ur5_crba")}
    rows = {}
    for robot in ("sea_arm", "ur5"):
        for alg in ("rnea", "crba"):
            rs = rust[f"{robot}_{alg}"]
            pw = cpp[robot][f"{alg}_wall_ns"]
            rows[f"{robot}/{alg}"] = {
                "rust_criterion_median_ns": round(rs, 1),
                "pinocchio_wall_median_ns": pw,
                "pinocchio_thread_cpu_median_ns": cpp[robot][f"{alg}_ns"],
                "ratio_rust_over_pinocchio_wall": round(rs / pw, 3),
                "rust_thread_cpu_median_ns": rcpu[robot][f"{alg}_ns"],
                "ratio_rust_over_pinocchio_thread_cpu": round(rcpu[robot][f"{alg}_ns"] / cpp[robot][f"{alg}_ns"], 3),
            }
    rounds.append({"pinocchio_start_utc": t0, "load_before_pinocchio": l0,
                   "criterion_start_utc": t1, "load_before_criterion": l1,
                   "end_utc": t2, "load_after_criterion": l2, "load_after_rust_thread_cpu": l3,
                   "mpc_vm_rti_thread_cpu_us": rcpu["mpc_vm_rti"]["median_cpu_us"],
                   "mpc_vm_ff2_rti_thread_cpu_us": rcpu.get("mpc_vm_ff2_rti", {}).get("median_cpu_us"),
                   "mpc_vm_wrench_rti_contact_thread_cpu_us": rcpu["mpc_vm_wrench_rti_contact"]["median_cpu_us"],
                   "observer_update_thread_cpu_us": rcpu["observer_update_cpu_us"],
                   "results": rows})
rep = {
    "generator": "tools/same_run_timing.sh",
    "method": "alternating runs in one script: Pinocchio C++ (tools/pinocchio_timing.cpp, wall-clock median of 201 batches x 2000 calls) then criterion (cargo bench -p sea-mpc --bench dynamics, --warm-up-time 1 --measurement-time 5, median), then the Rust thread-CPU timing with the C++ method (cargo run --release -p sea-mpc --example timing), twice; load average = /proc/loadavg (1, 5, 15 min)",
    "cpu": open("/proc/cpuinfo").read().split("model name")[1].split("\n")[0].strip(": "),
    "rounds": rounds,
}
json.dump(rep, open(dst, "w"), indent=2)
print(json.dumps(rep, indent=2))
PY
rm -rf "$OUT"

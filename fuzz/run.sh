#!/usr/bin/env bash
# The fuzz targets of volgraph (cargo-fuzz + libFuzzer, nightly toolchain only).
#
#   fuzz/run.sh seed                      seed corpora from committed files (fuzz/seed.py)
#   fuzz/run.sh build                     build every target (debug assertions on, ASan)
#   fuzz/run.sh run TARGET [RUNS] [SECS]  fuzz one target until RUNS executions or SECS
#                                         seconds (defaults 1000000 and 1800), then print
#                                         one summary line: executions, seconds, edges
#                                         (TIMEOUT=N: the per-input hang limit in seconds, default
#                                         5 for the graph and node targets, 2 for the volume
#                                         targets; raise it on a machine busy with other work)
#   fuzz/run.sh smoke [SECS]              build and run every target for about SECS seconds in
#                                         all (default 56; fixed seed and input counts); exits 0 with a message when
#                                         the nightly toolchain or cargo-fuzz is missing
#
# Every run: a crash, a hang (more than the per-input limit; see TIMEOUT) or one
# allocation over 1 GiB (-malloc_limit_mb=1024) stops it with the input in
# fuzz/artifacts/TARGET/. Replay one with
#   cargo test --test integration fuzz_regressions
# after copying it to fuzz/regressions/TARGET/ (that test runs every file there).
set -euo pipefail
cd "$(dirname "$0")/.."

TARGETS=(graph case_roundtrip param_value node_folder nifti nrrd dicom)

# The per-input hang limit: an input of the graph targets compiles the
# largest committed case (30 nodes) twice under ASan, up to about 1 s on
# the 2-core CI machine; a volume input takes under 0.1 s.
timeout_for() {
    case $1 in
        graph | case_roundtrip | param_value | node_folder) echo "${TIMEOUT:-5}" ;;
        *) echo "${TIMEOUT:-2}" ;;
    esac
}

options() {
    local t=$1
    local common=(-timeout="$(timeout_for "$t")" -rss_limit_mb=2048 -malloc_limit_mb=1024 -print_final_stats=1)
    case $t in
        graph | case_roundtrip | param_value) echo "${common[*]} -max_len=65536 -dict=fuzz/dict/graph.dict" ;;
        node_folder) echo "${common[*]} -max_len=65536 -dict=fuzz/dict/node.dict" ;;
        *) echo "${common[*]} -max_len=16384" ;;
    esac
}

have_fuzz() {
    if ! rustup toolchain list 2>/dev/null | grep -q '^nightly'; then
        echo "fuzz: no nightly toolchain (rustup toolchain install nightly); skipping the fuzz smoke run"
        return 1
    fi
    if ! cargo fuzz --version >/dev/null 2>&1; then
        echo "fuzz: installing cargo-fuzz"
        cargo install --locked cargo-fuzz >/dev/null 2>&1 || {
            echo "fuzz: cargo install cargo-fuzz failed; skipping the fuzz smoke run"
            return 1
        }
    fi
}

build() { cargo +nightly fuzz build -a; }

# Inputs a target runs in about SECS seconds on the CI machine (measured
# rates, seed corpus included).
smoke_runs() {
    local rate
    case $1 in
        case_roundtrip) rate=1500 ;;
        graph) rate=800 ;;
        nrrd) rate=500 ;;
        nifti) rate=180 ;;
        param_value) rate=150 ;;
        dicom) rate=120 ;;
        *) rate=100 ;;
    esac
    echo $((rate * $2))
}

# run TARGET RUNS SECS: fuzz, then one line from libFuzzer's final statistics.
run() {
    local t=$1 runs=${2:-1000000} secs=${3:-1800}
    mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t" fuzz/logs
    # Not under artifacts/: cargo-fuzz reports any new file there as the crash.
    local log="fuzz/logs/$t.log"
    local start=$SECONDS
    # The binary `build` made, run directly: `cargo fuzz run` would rebuild
    # the whole library whenever a source file changed.
    local bin="fuzz/target/x86_64-unknown-linux-gnu/release/$t"
    [ -x "$bin" ] || build
    # shellcheck disable=SC2046
    if ! "$bin" -artifact_prefix="fuzz/artifacts/$t/" $(options "$t") ${SEED:+-seed=$SEED} -runs="$runs" -max_total_time="$secs" "fuzz/corpus/$t" >"$log" 2>&1; then
        tail -n 60 "$log"
        echo "fuzz $t: FAILED after $((SECONDS - start)) s (log: $log, input: fuzz/artifacts/$t/)"
        return 1
    fi
    local execs edges slowest
    slowest=$(grep -a -o 'stat::slowest_unit_time_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -n1 || true)
    execs=$(grep -a -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -n1 || true)
    edges=$(grep -a -o 'cov: [0-9]*' "$log" | tail -n1 | grep -o '[0-9]*' || true)
    echo "fuzz $t: ${execs:-?} executions in $((SECONDS - start)) s, ${edges:-?} edges, corpus $(ls "fuzz/corpus/$t" | wc -l) inputs, slowest input ${slowest:-?} s, no crash, hang or allocation over 1 GiB"
}

case ${1:-} in
    seed) python3 fuzz/seed.py ;;
    build) build ;;
    run)
        [ $# -ge 2 ] || { echo "usage: fuzz/run.sh run TARGET [RUNS] [SECS]"; exit 2; }
        run "$2" "${3:-1000000}" "${4:-1800}"
        ;;
    smoke)
        have_fuzz || exit 0
        total=${2:-56}
        each=$((total / ${#TARGETS[@]}))
        [ "$each" -ge 1 ] || each=1
        build
        python3 fuzz/seed.py
        failed=0
        # A fixed seed and a fixed number of inputs per target (about the
        # seconds asked for on the 2-core CI machine), so that a smoke run's
        # outcome depends on the code, not on the machine's speed; the time
        # is a cap on top.
        for t in "${TARGETS[@]}"; do
            SEED=1 run "$t" "$(smoke_runs "$t" "$each")" "$((each * 4))" || failed=1
        done
        exit $failed
        ;;
    *)
        sed -n '2,21p' "$0"
        exit 2
        ;;
esac

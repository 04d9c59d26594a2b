#!/usr/bin/env bash
# Builds the fuzz targets and runs each in turn for SECONDS (default 60), one process at a
# time: fuzz/run.sh [SECONDS] [TARGET...]
#
# Needs cargo-fuzz (`cargo install cargo-fuzz`). On a stable toolchain RUSTC_BOOTSTRAP=1
# lets rustc take the nightly flags cargo-fuzz passes (-Z sanitizer=address and the
# coverage options); FUZZ_SANITIZER=none builds without AddressSanitizer where it is not
# available. Each target starts from fuzz/corpus/TARGET (kept between runs, not committed),
# the seeds in fuzz/seeds/TARGET and the files of its format under tests/data (the test
# scenes, the hostile inputs and the fuzz regressions). Crashing inputs land in
# fuzz/artifacts/TARGET; the script ends non-zero if any target found one.

set -uo pipefail

seconds=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(obj mtl ply gltf scene)

root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root" || exit 1
export RUSTC_BOOTSTRAP=1
sanitizer=${FUZZ_SANITIZER:-address}

cargo fuzz build --fuzz-dir fuzz --sanitizer "$sanitizer" || exit 1

failed=()
for target in "${targets[@]}"; do
    corpus=fuzz/corpus/$target
    mkdir -p "$corpus"
    # The repository's own files of the target's format seed the corpus (once).
    case $target in
        obj) pattern='*.obj' ;;
        mtl) pattern='*.mtl' ;;
        ply) pattern='*.ply' ;;
        gltf) pattern='*.gl[tb]*' ;;
        scene) pattern='*.toml' ;;
    esac
    find tests/data -name "$pattern" -size -64k |
        while read -r f; do cp -n "$f" "$corpus/seed-$(echo "$f" | tr / _)"; done
    dirs=("$corpus" "fuzz/seeds/$target")
    echo "== fuzzing $target for $seconds s"
    # -timeout: an input taking longer is a hang; -rss_limit_mb: more memory is a huge
    # allocation; -max_len: inputs up to 16 KiB.
    if ! cargo fuzz run --fuzz-dir fuzz --sanitizer "$sanitizer" "$target" "${dirs[@]}" -- \
        -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=16384 \
        -dict="fuzz/dict/$target.dict" -print_final_stats=1; then
        failed+=("$target")
    fi
done

if [ ${#failed[@]} -gt 0 ]; then
    echo "crashes found by: ${failed[*]} (inputs in fuzz/artifacts/)"
    exit 1
fi
echo "no crashes in ${targets[*]}"

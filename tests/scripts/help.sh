#!/usr/bin/env bash
# Every script of scripts/ answers --help with its usage and exits 0 at once, doing nothing
# else (scripts/test --help once ran the whole suite); those that take no arguments refuse one.
set -uo pipefail
source_dir=$1
status=0
fail() { echo "FAIL: $*" >&2; status=1; }
for script in "$source_dir"/scripts/*; do
    [[ -x $script ]] || continue
    name=scripts/$(basename "$script")
    for flag in --help -h; do
        out=$(cd "$(mktemp -d)" && timeout 10 "$script" "$flag" 2>&1)
        code=$?
        [[ $code -eq 0 ]] || fail "$name $flag exited $code"
        grep -q "$name" <<< "$out" || fail "$name $flag does not name itself: $out"
    done
done
for name in test example setup; do
    out=$(timeout 10 "$source_dir/scripts/$name" extra 2>&1)
    code=$?
    [[ $code -eq 2 ]] || fail "scripts/$name extra exited $code, not 2"
    grep -q "takes no arguments" <<< "$out" || fail "scripts/$name extra: $out"
done
exit $status

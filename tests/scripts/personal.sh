#!/usr/bin/env bash
# scripts/personal hidden, small: it prints a line per seed and the medians, and with
# --learn-true-profile the hidden runs' learners are told the values: fewer negative actions
# in the first 100 traces than without, the fully known runs the same.
set -uo pipefail
source_dir=$1 rapport=$2
status=0
fail() { echo "FAIL: $*" >&2; status=1; }
run() { RAPPORT=$rapport "$source_dir/scripts/personal" hidden --seeds 3 --traces 100 --algorithms oracle "$@" 2>/dev/null; }
plain=$(run) || fail "scripts/personal hidden exited $?"
told=$(run --learn-true-profile) || fail "scripts/personal hidden --learn-true-profile exited $?"
# "  median  47.5 / 100.5 (median ratio 1.93) ...": the known and the hidden figures.
figures() { sed -n 's/^  median  \([0-9.]*\) \/ \([0-9.]*\) .*/\1 \2/p' <<< "$1"; }
read -r known hidden <<< "$(figures "$plain")"
read -r known_told hidden_told <<< "$(figures "$told")"
[[ -n ${hidden:-} && -n ${hidden_told:-} ]] || fail "no medians line: $plain / $told"
[[ $(grep -c '^ *[0-9]\+ \+[0-9]\+ / [0-9]\+' <<< "$plain") -eq 3 ]] || fail "not one line per seed: $plain"
[[ ${known:-} == "${known_told:-}" ]] || fail "the fully known runs differ: $known against $known_told"
python3 -c "import sys; sys.exit(not float(sys.argv[1]) < float(sys.argv[2]))" "${hidden_told:-0}" "${hidden:-0}" ||
    fail "told the values, the hidden runs made $hidden_told negative actions against $hidden"
grep -q -- "--learn-true-profile" <<< "$told" || fail "the told run does not say so: $told"
RAPPORT=$rapport "$source_dir/scripts/personal" exceptions --learn-true-profile > /dev/null 2>&1
[[ $? -eq 2 ]] || fail "exceptions --learn-true-profile was not refused with exit 2"
exit $status

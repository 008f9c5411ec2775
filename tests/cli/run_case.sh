#!/usr/bin/env bash
# Runs one CLI golden case: `cmd` is a bash script run in a scratch copy of the case folder,
# with `rapport` on PATH and the repository's examples/ linked in; its stdout, stderr and exit
# code must equal `expect`. RAPPORT_UPDATE_GOLDEN=1 rewrites `expect` instead.
set -uo pipefail
rapport=$1 case_dir=$2 source_dir=$3
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
cp -r "$case_dir"/. "$scratch"/
rm -f "$scratch/expect"
ln -s "$source_dir/examples" "$scratch/examples"
mkdir -p "$scratch/.bin" && ln -s "$rapport" "$scratch/.bin/rapport"
cd "$scratch"
PATH="$scratch/.bin:$PATH" bash ./cmd >"$scratch/.stdout" 2>"$scratch/.stderr"
code=$?
actual=$(printf 'stdout:\n%s\nstderr:\n%s\nexit: %s\n' "$(cat .stdout)" "$(cat .stderr)" "$code")
if [[ -n "${RAPPORT_UPDATE_GOLDEN:-}" ]]; then
    printf '%s\n' "$actual" >"$case_dir/expect"
    exit 0
fi
if ! diff -u "$case_dir/expect" <(printf '%s\n' "$actual"); then
    echo "case $(basename "$case_dir"): output differs from expect (above)" >&2
    exit 1
fi

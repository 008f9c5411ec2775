#!/usr/bin/env bash
# Every script of scripts/ answers --help with its usage and exits 0 at once, doing nothing
# else (scripts/test --help once ran the whole suite); those that take no arguments refuse one.
# A script is run only once its text shows the check before its first command, so that one
# without it fails here instead of starting its work.
set -uo pipefail
source_dir=$1
status=0
fail() { echo "FAIL: $*" >&2; status=1; }
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
help_check='[[ ${1:-} == -h || ${1:-} == --help ]]'
# Line N of a script's commands, after its leading comment: the first must be the --help
# check, and in a script without arguments the second their refusal.
command_line() { sed -n '2,$p' "$1" | grep -v '^#' | sed -n "$2p"; }
for script in "$source_dir"/scripts/*; do
    name=scripts/$(basename "$script")
    [[ -x $script ]] || { fail "$name is not executable"; continue; }
    if [[ $(command_line "$script" 1) != "$help_check"* ]]; then
        fail "$name does not check for --help before anything else"
        continue
    fi
    for flag in --help -h; do
        out=$(cd "$scratch" && timeout 10 "$script" "$flag" 2>&1)
        code=$?
        [[ $code -eq 0 ]] || fail "$name $flag exited $code"
        grep -q "$name" <<< "$out" || fail "$name $flag does not name itself: $out"
    done
done
for name in test example setup; do
    script=$source_dir/scripts/$name
    if [[ $(command_line "$script" 2) != *"takes no arguments"* ]]; then
        fail "scripts/$name does not refuse arguments before anything else"
        continue
    fi
    out=$(cd "$scratch" && timeout 10 "$script" extra 2>&1)
    code=$?
    [[ $code -eq 2 ]] || fail "scripts/$name extra exited $code, not 2"
    grep -q "takes no arguments" <<< "$out" || fail "scripts/$name extra: $out"
done
exit $status

#!/usr/bin/env bash
# Installs the build into a scratch prefix, builds tests/consumer against it and runs it.
set -euo pipefail
build=$1 source=$2 flags=${3:-} # the build's compiler flags (sanitizers must match)
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
cmake --install "$build" --prefix "$scratch/prefix" >/dev/null
cmake -S "$source/tests/consumer" -B "$scratch/build" -G Ninja -DCMAKE_PREFIX_PATH="$scratch/prefix" \
    -DCMAKE_CXX_FLAGS="$flags" >/dev/null
cmake --build "$scratch/build" >/dev/null
printf 'rules for video_projection\nreward propose_sports when age = adult and gender = male => +1\n' > "$scratch/learned.rules"
out=$("$scratch/build/robot_app" "$source/examples/video_projection/video.domain" "$scratch/learned.rules")
echo "$out"
[[ "$out" == "propose_sports (reward +1) because: reward propose_sports when age = adult and gender = male => +1" ]]
test -x "$scratch/prefix/bin/rapport"

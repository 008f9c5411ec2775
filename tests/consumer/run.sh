#!/usr/bin/env bash
# Installs the build into a scratch prefix, builds tests/consumer against it alone and runs it:
# decide, answer "no", learn, decide again, on examples/video_projection.
set -euo pipefail
build=$1 source=$2 flags=${3:-} # the build's compiler flags (sanitizers must match)
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
cmake --install "$build" --prefix "$scratch/prefix" >/dev/null
# Only the public API is installed: no internal header, so none can be used.
headers=$(cd "$scratch/prefix/include" && find . -type f | sort)
if [[ "$headers" != "./rapport/robot.hpp" ]]; then
    echo "installed headers other than rapport/robot.hpp:" $headers >&2
    exit 1
fi
cmake -S "$source/tests/consumer" -B "$scratch/build" -G Ninja -DCMAKE_PREFIX_PATH="$scratch/prefix" \
    -DCMAKE_CXX_FLAGS="$flags" >/dev/null
cmake --build "$scratch/build" >/dev/null
printf 'rules for video_projection\nreward propose_sports when age = adult and gender = male => +1\n' > "$scratch/hand.rules"
out=$(cd "$scratch" && "$scratch/build/robot_app" "$source/examples/video_projection/video.domain" \
    hand.rules robot.db learned.rules)
echo "$out"
expected="decide genre: propose_sports (reward 1, value 1) because: reward propose_sports when age = adult and gender = male => +1
ann answers: no
stored the interaction: 1 feedback reward
learn (direct): 1 feedback reward consumed
  added: reward propose_sports when age = adult and gender = male and noise = high and daytime = evening and brightness = low => -1
decide genre: propose_fairy_cartoon (reward 0, value 0) because: no rule matched: the default reward 0
  instead of propose_sports (reward -1): reward propose_sports when age = adult and gender = male and noise = high and daytime = evening and brightness = low => -1
ok: propose_sports is no longer chosen: the learned rule gives it -1"
diff <(echo "$expected") <(echo "$out")
# The learner wrote its file; the hand-written one is as it was.
grep -q 'reward propose_sports when age = adult and gender = male and noise = high' "$scratch/learned.rules"
test "$(cat "$scratch/hand.rules")" = "$(printf 'rules for video_projection\nreward propose_sports when age = adult and gender = male => +1')"
test -x "$scratch/prefix/bin/rapport"

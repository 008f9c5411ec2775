#!/usr/bin/env bash
# How robot.kb, a real schema-6 knowledge base, was made: with the rapport of commit 90815b0 (the
# last to write schema 6) as `rapport` on PATH, run from the repository's root. traces.jsonl is
# what it ingested; test_migration.cpp upgrades a copy to schema 7 and reads every trace back.
set -euo pipefail
export SOURCE_DATE_EPOCH=1765630000
E=$PWD/examples/video_projection
out=$PWD/tests/kb/data/schema6
rm -rf /tmp/rapport-schema6 && mkdir -p /tmp/rapport-schema6 && cd /tmp/rapport-schema6
rapport simulate --domain $E/video.domain --users $E/users.rules --algorithm direct --traces 12 \
    --noise 0.25 --seed 6 --kb sim.kb > /dev/null 2>&1
rapport kb export --kb sim.kb > traces.jsonl
rapport ingest --kb robot.kb --domain $E/video.domain traces.jsonl
sqlite3 robot.kb 'PRAGMA wal_checkpoint(TRUNCATE); VACUUM;' > /dev/null # smaller, the same rows
rapport kb stats --kb robot.kb > "$out/stats.txt"
cp robot.kb traces.jsonl "$out/"

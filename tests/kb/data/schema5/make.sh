#!/usr/bin/env bash
# How robot.kb, a real schema-5 knowledge base, was made: with the rapport of commit 4d42ce3 (the
# last to write schema 5) as `rapport` on PATH, run from the repository's root. The knowledge
# base and its rule files were made in /tmp/rapport-schema5/proj, which test_migration.cpp
# replaces by its own folder in rule_files.path before it opens the file with the new code.
# The *.json and stats.txt files are what that rapport printed about it: the migrated file
# must print the same.
set -euo pipefail
export SOURCE_DATE_EPOCH=1765630000
E=$PWD/examples/video_projection
out=$PWD/tests/kb/data/schema5
rm -rf /tmp/rapport-schema5 && mkdir -p /tmp/rapport-schema5/proj/rules && cd /tmp/rapport-schema5
rapport simulate --domain $E/video.domain --users $E/users.rules --algorithm direct --traces 30 \
    --noise 0.25 --seed 4 --kb sim.kb > /dev/null 2>&1
rapport kb export --kb sim.kb > proj/traces.jsonl
cd proj
rapport ingest --kb robot.kb --domain $E/video.domain traces.jsonl
rapport learn --kb robot.kb --domain $E/video.domain --rules rules/general.rules > /dev/null
rapport learn --kb robot.kb --domain $E/video.domain --rules rules/robust.rules --algorithm robust \
    > /dev/null
rapport review --kb robot.kb --domain $E/video.domain --rules rules/general.rules --resolve 1 \
    --split age --reviewer alice --note "children differ"
rapport review --kb robot.kb --resolve 2 --keep-rule --reviewer bob --note noise
rapport review --kb robot.kb --resolve 3 --keep-feedback --reviewer bob
rapport review --kb robot.kb --resolve 4 --missing-attribute "weather: rainy mornings" \
    --reviewer carol
printf 'show 5\nskip looked fine\n' |
    rapport review --kb robot.kb --domain $E/video.domain --rules rules/general.rules \
        --reviewer dave > /dev/null
rapport learn --kb robot.kb --domain $E/video.domain --rules rules/general.rules > /dev/null 2>&1
sqlite3 robot.kb 'PRAGMA wal_checkpoint(TRUNCATE); VACUUM;' > /dev/null # smaller, the same rows
rapport review --kb robot.kb --list --format json > "$out/list.json"
rapport review --kb robot.kb --divided --format json > "$out/divided.json"
rapport kb stats --kb robot.kb > "$out/stats.txt"
mkdir -p "$out/rules"
cp robot.kb traces.jsonl "$out/"
cp rules/general.rules rules/robust.rules "$out/rules/"

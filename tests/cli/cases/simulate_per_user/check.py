# Recounts --per-user-csv from what it must agree with: the traces of the run (--kb export),
# and the per-block totals of --csv, which the simulator itself counts.
import csv, json, sys
from collections import defaultdict

per_user, totals = sys.argv[1], sys.argv[2]
traces = sys.argv[3] if len(sys.argv) > 3 else None
rows = list(csv.DictReader(open(per_user)))
seeded = "seed" in rows[0]
key = lambda r: (r["algorithm"], r.get("seed", ""))
exceptional = {"u2"}  # the users with a `for user` like in users.rules

# exceptional and user_trace, row by row, in the order of the traces
counted = defaultdict(int)
for r in rows:
    counted[key(r) + (r["user"],)] += 1
    assert int(r["user_trace"]) == counted[key(r) + (r["user"],)], r
    assert r["exceptional"] == ("1" if r["user"] in exceptional else "0"), r

# the sums per algorithm (and seed) are those of --csv
sums = defaultdict(lambda: [0, 0, 0])
for r in rows:
    s = sums[key(r)]
    s[0] += 1; s[1] += int(r["actions"]); s[2] += int(r["negative_actions"])
blocks = defaultdict(lambda: [0, 0, 0])
for b in csv.DictReader(open(totals)):
    s = blocks[key(b)]
    s[0] += int(b["traces"]); s[1] += int(b["actions"]); s[2] += int(b["negative_actions"])
assert sums == blocks, (dict(sums), dict(blocks))

# one algorithm's rows are its traces: user, actions and "no" answers, one by one
if traces:
    expected = []
    for line in open(traces):
        t = json.loads(line)
        robot = sum(o["kind"] == "robot" for o in t["obsels"])
        no = sum(o["kind"] == "user" and o["feedback"] == "no" for o in t["obsels"])
        expected.append((t["user"], robot, no))
    got = [(r["user"], int(r["actions"]), int(r["negative_actions"])) for r in rows]
    assert got == expected, (got[:5], expected[:5])
    print("rows = traces:", len(got))
print("checked", len(rows), "rows;", "seed column" if seeded else "no seed column", "; runs:",
      ", ".join("/".join(filter(None, k)) for k in sorted(sums)))

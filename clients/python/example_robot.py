#!/usr/bin/env python3
"""An example robot loop against `rapport serve`: one interaction, every phase, until accepted."""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rapport_client import Client, RapportError  # noqa: E402

# The scripted user: answers yes to these actions (a child, female, in the evening), no otherwise.
LIKES = {"move_children_bedroom", "propose_episode", "propose_fairy_cartoon", "set_volume_low",
         "set_light_low", "start_projecting"}


def ask(action, interactive):
    if not interactive:
        return "yes" if action in LIKES else "no"
    while True:
        answer = input(f"robot: {action}? [yes/no] ").strip()
        if answer in ("yes", "no"):
            return answer


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--url", default="http://127.0.0.1:8080")
    ap.add_argument("--token-file")
    ap.add_argument("--user", default="ann")
    ap.add_argument("--interactive", action="store_true", help="ask the user on stdin")
    ap.add_argument("--wait", action="store_true", help="end with wait=true (answer after learning)")
    args = ap.parse_args()
    token = open(args.token_file).read().strip() if args.token_file else None
    profile = {"age": "child", "gender": "female"}
    context = {"noise": "low", "daytime": "evening", "brightness": "low"}
    with Client(args.url, token=token) as robot:
        try:
            started = robot.start(args.user, profile, context)
            trace = started["trace"]
            print(f"trace {trace}: phases {', '.join(started['phases'])}")
            for phase in started["phases"]:
                while True:  # decide again in this phase after a refusal (refused actions excluded)
                    decision = robot.decide(trace, phase=phase)
                    action = decision["action"]
                    if action is None:
                        print(f"{phase}: no action left")
                        break
                    robot.record(trace, {"kind": "robot", "action": action})
                    answer = ask(action, args.interactive)
                    robot.record(trace, {"kind": "user", "feedback": answer})
                    print(f"{phase}: {action} -> {answer}")
                    if answer == "yes":
                        break
            ended = robot.end(trace, wait=args.wait)
            print(f"ended {trace}: {ended['feedback_rewards']} feedback rewards, "
                  f"learning {ended['learning']['state']}")
        except RapportError as e:
            print(f"example_robot: {e}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

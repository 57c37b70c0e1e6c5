"""Expert quality: the clean PID expert on the test town under the test weathers, regular traffic,
all four CoRL2017 suites (25 routes each). Prints a markdown table, then one JSON line.

Usage: python benchmarks/expert_quality.py [--density regular] [--seed 0]
       python benchmarks/expert_quality.py --scenario highway:intersection [--repeats 3]

``--scenario`` evaluates that scenario alone (any family, its own density unless --density is
given) over all its routes, ``--repeats`` times with seeds seed, seed+1, ...

The expert reads the privileged state (and ground truth), never the image, so it runs without a
camera; the weather is still drawn and recorded per episode.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

from aco_bench.envs import make_env
from aco_bench.evaluate.runner import evaluate_suite
from aco_bench.expert import PIDExpert, load_expert_settings

SUITES = ("town02-straight", "town02-one-turn", "town02-navigation", "town02-navigation-dynamic")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--density", default=None, help="Traffic density (default: regular; with --scenario its own).")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenario", default=None, help="Evaluate this scenario only (e.g. highway:intersection).")
    parser.add_argument("--repeats", type=int, default=1, help="With --scenario: passes over its routes.")
    args = parser.parse_args()
    settings = load_expert_settings()
    rows, summary = [], {}
    suites = (args.scenario,) if args.scenario else SUITES
    density = args.density or (None if args.scenario else "regular")
    for scenario in suites:
        env = make_env(scenario, camera=None, density=density)
        try:
            records = [r for k in range(args.repeats if args.scenario else 1)
                       for r in evaluate_suite(env, PIDExpert(settings, env), args.seed + k)]
            density_name = env.density_name
        finally:
            env.close()
        errors = [r.error for r in records if r.error]
        if errors:
            print(f"{scenario}: {len(errors)} episodes failed with an error, the first:\n{errors[0]}")
        n = len(records)
        succ = sum(r.success for r in records)
        causes = Counter(r.cause for r in records if not r.success)
        infr = Counter()
        for r in records:
            infr.update({k: v for k, v in r.infractions.items() if v})
        fault = sum(r.at_fault_collisions for r in records)
        rows.append(f"| {scenario} | {density_name} | {succ}/{n} ({100 * succ / n:.0f} %) | "
                    f"{sum(r.route_completion for r in records) / n:.3f} | {fault} | "
                    f"{dict(infr) or '-'} | {dict(causes) or '-'} |")
        summary[scenario] = {"success_rate": succ / n, "episodes": n, "at_fault_collisions": fault, "infractions": dict(infr)}
    print("| scenario | traffic | success | route completion | at-fault collisions | infractions (events) | failures |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    print("\n".join(rows))
    total = sum(v["success_rate"] for v in summary.values()) / len(summary)
    print(json.dumps({"expert_success_rate": round(total, 4), "suites": summary}))


if __name__ == "__main__":
    main()

"""What the child model produces under random proposals (the table in docs/child-model.md).

Run: ``.venv/bin/python -m bench.child_model [--seeds 5] [--steps 1000]``
"""

from __future__ import annotations

import argparse

import numpy as np

from app.engine import run
from app.learner import make_learner
from app.sim import PROFILES, ChildEnv
from app.supervisor import ScriptedSupervisor


def main() -> None:
    """Print performance checkpoints and the executed-action mix per profile and condition."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=1000)
    args = parser.parse_args()
    marks = [0, 100, 500, args.steps]
    print(
        "| profile | condition | performance at steps "
        + " / ".join(map(str, marks))
        + " | executed actions (enc / wave / prop) |"
    )
    print("|---|---|---|---|")
    for name, profile in PROFILES.items():
        for condition in ("supervised", "unsupervised"):
            perf, mix = [], np.zeros(3)
            for seed in range(args.seeds):
                sup = ScriptedSupervisor(profile.motivation_threshold, profile.engagement_threshold)
                records = run(
                    ChildEnv(name), make_learner("random", seed=seed), sup, args.steps, seed, condition
                )  # type: ignore[arg-type]
                p = [r.state[0] for r in records] + [records[-1].state_after[0]]
                perf.append([p[min(m, args.steps)] for m in marks])
                mix += np.bincount([r.executed_action for r in records], minlength=3)
            p_txt = " / ".join(f"{v:.2f}" for v in np.mean(perf, axis=0))
            m_txt = " / ".join(f"{v:.2f}" for v in mix / mix.sum())
            print(f"| {name} | {condition} | {p_txt} | {m_txt} |")


if __name__ == "__main__":
    main()

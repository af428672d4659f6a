"""Two evaluated run dirs compared episode by episode, in every evaluation they share.

``python -m failsafe_nav.tools.paired RUN_A RUN_B [--out FILE.md]``: for the run's own held-out
evaluation and each ``eval_under/<name>/`` (other localisers, ``map_<name>``: other maps) found in
both, the success of each at its own stop and A's minus B's, paired over the same episodes with its
95% interval (:func:`~failsafe_nav.reporting.references.paired_difference`, which refuses files
that do not hold the same episodes). The reading the issue asks of a reference: how much of a gap
is the planner's information and how much the policy's.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from failsafe_nav.reporting.markdown import pipe_table
from failsafe_nav.reporting.references import episode_column, paired_difference
from failsafe_nav.reporting.run_folder import EPISODES, UNDER

OWN = "as evaluated"  # the run dir's own episodes.csv


def evaluations(run_dir: Path) -> dict[str, Path]:
    """name -> episodes.csv of each evaluation of ``run_dir`` (its own, then ``eval_under/*``)."""
    found = {OWN: run_dir / EPISODES} if (run_dir / EPISODES).is_file() else {}
    for path in sorted((run_dir / UNDER).glob(f"*/{EPISODES}")):
        found[path.parent.name] = path
    return found


def success_rate(path: Path) -> float:
    outcomes = episode_column(path, "outcome")
    return sum(o == "success" for o in outcomes) / len(outcomes)


def compare(first: Path, second: Path) -> list[list[str]]:
    """One table row per evaluation both run dirs hold."""
    mine, theirs = evaluations(first), evaluations(second)
    shared = [name for name in mine if name in theirs]
    if not shared:
        raise SystemExit(f"{first} and {second} share no evaluation (no episodes.csv in both)")
    rows = []
    for name in shared:
        paired = paired_difference(mine[name], theirs[name])
        low, high = paired["ci95"]
        rows.append(
            [
                name,
                f"{100 * success_rate(mine[name]):.1f}",
                f"{100 * success_rate(theirs[name]):.1f}",
                f"{paired['mean']:+.1f} [{low:+.1f}, {high:+.1f}]",
                str(paired["episodes"]),
            ]
        )
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("first", type=Path)
    parser.add_argument("second", type=Path)
    parser.add_argument("--out", type=Path, help="also write the table here (markdown)")
    args = parser.parse_args(argv)
    header = [
        "evaluation",
        f"{args.first.name} success %",
        f"{args.second.name} success %",
        "paired difference (points, 95%)",
        "episodes",
    ]
    table = pipe_table(header, compare(args.first, args.second))
    print(table)
    if args.out is not None:
        args.out.write_text(table + "\n")


if __name__ == "__main__":
    main()

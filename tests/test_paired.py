"""Two run dirs compared episode by episode (``python -m failsafe_nav.tools.paired``)."""

import pytest

from failsafe_nav.tools.paired import compare, main

HEADER = "episode,outcome,straight_distance\n"


def _run(folder, outcomes, distances=None, under=None):
    target = folder / "eval_under" / under if under else folder
    target.mkdir(parents=True, exist_ok=True)
    distances = distances or [10.0 + i for i in range(len(outcomes))]
    rows = "".join(f"{i},{o},{d}\n" for i, (o, d) in enumerate(zip(outcomes, distances)))
    (target / "episodes.csv").write_text(HEADER + rows)


def test_the_paired_difference_of_two_runs_on_the_same_episodes(tmp_path, capsys):
    a, b = tmp_path / "learned", tmp_path / "planner"
    _run(a, ["success", "success", "timeout", "success"])
    _run(b, ["success", "collision", "success", "timeout"])
    _run(a, ["success", "timeout"], under="map_strait")
    _run(b, ["success", "success"], under="map_strait")
    _run(b, ["success"], under="map_inlet")  # only one of them has it: left out
    rows = compare(a, b)
    assert [row[0] for row in rows] == ["as evaluated", "map_strait"]
    # differences +0, +1, -1, +1: mean +25 points; sd 0.957 -> half width 1.96 * 0.957 / 2 = 93.8
    assert rows[0][1:3] == ["75.0", "50.0"] and rows[0][3] == "+25.0 [-68.8, +118.8]" and rows[0][4] == "4"
    assert rows[1][3].startswith("-50.0")
    main([str(a), str(b), "--out", str(tmp_path / "paired.md")])
    assert "| map_strait | 50.0 | 100.0 |" in capsys.readouterr().out
    assert (tmp_path / "paired.md").read_text().startswith("| evaluation |")


def test_runs_on_different_episodes_are_refused(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    _run(a, ["success", "success"], [10.0, 11.0])
    _run(b, ["success", "success"], [10.0, 12.5])
    with pytest.raises(ValueError, match="do not hold the same episodes"):
        compare(a, b)

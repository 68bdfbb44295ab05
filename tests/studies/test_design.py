"""A study's design: the file, its errors in words, and the balanced Latin square."""

from __future__ import annotations

import itertools
from collections import Counter
from pathlib import Path

import pytest

from app.studies.design import StudyError, balanced_latin_square, code_of, from_dict, load

STUDY = """
name = "SPARC vs Wizard-of-Oz vs random"
protocol = "Supervise the robot."
participants = 12
practice_steps = 20

[[conditions]]
name = "sparc"
learner = "sparc"
child = "high"
steps = 300

[[conditions]]
name = "wizard"
learner = "wizard"
child = { motivation_threshold = 0.7, engagement_threshold = 0.5 }
steps = 300

[[conditions]]
name = "random"
learner = "random"
child = "low"
steps = 300
countdown_s = 2.0
"""


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_the_square_is_balanced_for_position_and_carry_over(n: int) -> None:
    rows = balanced_latin_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for row in rows:
        assert sorted(row) == list(range(n))
    for position in range(n):  # each condition in each position equally often
        assert len(set(Counter(row[position] for row in rows).values())) == 1
    follows = Counter((a, b) for row in rows for a, b in itertools.pairwise(row))
    if n > 1:  # each condition follows each other equally often (first-order carry-over)
        assert len(follows) == n * (n - 1) and len(set(follows.values())) == 1


def test_a_study_file_gives_its_conditions_and_orders(tmp_path: Path) -> None:
    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    design = load(path)
    assert [c.name for c in design.conditions] == ["sparc", "wizard", "random"]
    assert design.condition("wizard").countdown_s is None  # the operator chooses every action
    assert design.condition("wizard").child == (0.7, 0.5)
    assert design.condition("random").countdown_s == 2.0 and design.practice_steps == 20
    orders = [design.order_of(k) for k in range(design.participants)]
    assert len(set(orders)) == 6 and all(sorted(o) == sorted(("sparc", "wizard", "random")) for o in orders)
    assert orders[0] == orders[6]  # the square repeats after its six rows
    assert [code_of(k) for k in (0, 8, 99)] == ["P01", "P09", "P100"]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"conditions": []}, "list of conditions"),
        ({"participants": 0}, "participants must be a whole number"),
        ({"participants": True}, "participants must be a whole number"),
        ({"colour": "blue"}, "unknown setting colour"),
        ({"conditions": [{"name": "a", "learner": "oracle", "steps": 10}]}, "unknown learner 'oracle'"),
        ({"conditions": [{"name": "a", "steps": 0}]}, "steps must be a whole number"),
        ({"conditions": [{"name": "a", "steps": 5, "child": "medium"}]}, "unknown child 'medium'"),
        (
            {"conditions": [{"name": "a", "steps": 5, "countdown_s": 0.1}]},
            "'a': countdown_s must be greater than or equal to 0.5",
        ),
        ({"conditions": [{"name": "a", "steps": 5}, {"name": "a", "steps": 5}]}, "names must differ"),
        (
            {"conditions": [{"name": "a", "steps": 5, "child": {"motivation_threshold": 2}}]},
            "motivation_threshold must be less than",
        ),
        (
            {
                "conditions": [
                    {
                        "name": "a",
                        "steps": 5,
                        "countdown_policy": "scaled",
                        "countdown_min_s": 9,
                        "countdown_max_s": 3,
                    }
                ]
            },
            "must not be more than countdown_max_s",
        ),
    ],
)
def test_a_bad_design_is_refused_in_words(change: dict, message: str) -> None:
    base = {"name": "s", "conditions": [{"name": "a", "steps": 5}]}
    with pytest.raises(StudyError, match=message):
        from_dict({**base, **change})


def test_a_file_that_is_not_toml_or_not_there(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed")
    with pytest.raises(StudyError, match="not a valid TOML file"):
        load(bad)
    with pytest.raises(StudyError, match="cannot read the study file"):
        load(tmp_path / "missing.toml")

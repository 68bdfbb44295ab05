"""The sparc learner's one config: every knob documented once, the docs' table is the config's."""

from __future__ import annotations

import re
from dataclasses import asdict, fields
from pathlib import Path

import pytest

from app.learner import make_learner
from app.learner.settings import PARTS, SparcConfig, knob_table

DOCS = Path(__file__).resolve().parents[2] / "docs" / "learners.md"


def test_the_knob_table_in_the_docs_is_the_configs() -> None:
    text = DOCS.read_text()
    found = re.search(r"<!-- knobs -->\n(.*?)\n<!-- /knobs -->", text, re.S)
    assert found, "docs/learners.md needs the knob table between <!-- knobs --> and <!-- /knobs -->"
    assert found.group(1).strip() == knob_table(), "regenerate it: python -m app.learner.settings"


def test_every_knob_has_a_part_and_a_doc_and_is_a_constructor_parameter() -> None:
    for f in fields(SparcConfig):
        assert f.metadata["part"] in PARTS and len(f.metadata["doc"]) > 10, f.name
        assert getattr(SparcConfig(**{f.name: f.default}), f.name) == f.default
    assert len(knob_table().splitlines()) == 2 + len(fields(SparcConfig))


def test_a_config_saved_by_an_earlier_version_loads() -> None:
    old = {**asdict(SparcConfig()), "updates_per_step": 1, "change_strength": 0.0, "change_shrink": 0.3}
    old["change_boost"] = old.pop("boost")
    assert SparcConfig.from_saved(old) == SparcConfig()


def test_make_learner_takes_every_knob_by_name() -> None:
    learner = make_learner("sparc", seed=0, tree_slack=3, forget_updates=4)
    assert learner.config.tree_slack == 3 and learner.config.forget_updates == 4  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="tree_slack"):
        SparcConfig(tree_slack=-1)

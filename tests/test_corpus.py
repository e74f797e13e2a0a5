"""Every model file of the public packages in the test extra: load, FK, export, physics kept.

The corpus (``tests/corpus.py``): dm-control's MJCF files and example-robot-data's URDFs. A file
the reference refuses (MuJoCo does not compile it, yourdfpy does not read it) is skipped; every
other file must load in kinid with FK equal to the reference's to 1e-9 on every body and site,
and its export, after the geometry was changed as an identification would and trackers were
added, must compile (read back) with the model's FK and keep its physics.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.corpus import TOL, check_file, corpus

pytestmark = pytest.mark.slow

FILES = corpus()
MINIMUM = {"dm-control": 50, "example-robot-data": 60}


def test_the_corpus_is_there() -> None:
    """The packages are installed (the test extra) and ship the files the docs count.

    The counts are the corpus table of ``docs/guide/models.md`` ("Third-party models").
    """
    for package, count in MINIMUM.items():
        found = sum(p == package for p, _ in FILES)
        assert found >= count, f"{package}: {found} model files; is the test extra installed?"


@pytest.mark.parametrize("identified", [False, True], ids=["as-read", "identified"])
@pytest.mark.parametrize(
    "package,path", FILES, ids=[f"{p}:{Path(f).parent.name}/{Path(f).name}" for p, f in FILES]
)
def test_model_file(tmp_path: Path, package: str, path: Path, identified: bool) -> None:
    outcome = check_file(package, path, tmp_path, identified=identified)
    if outcome.stage == "reference-refuses":
        pytest.skip(f"the reference refuses it: {outcome.detail[:200]}")
    assert outcome.stage == "ok", f"{outcome.stage}: {outcome.detail}"
    assert outcome.fk_error <= TOL and outcome.export_fk_error <= TOL

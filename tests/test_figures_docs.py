"""The docs' generated blocks match what the committed full run (docs/full-run/claims.json,
meta.json) gives (issue 13 part 3)."""

from __future__ import annotations

import pathlib

import pytest

from linkacq.figures import docs

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_committed_doc_blocks_match_the_committed_run():
    assert docs.stale(ROOT) == [], "run python scripts/gen_docs.py"


def test_every_doc_file_has_generated_blocks_and_names_are_known():
    for rel in docs.DOC_FILES:
        text = (ROOT / rel).read_text(encoding="utf-8")
        names = docs._BLOCK.findall(text)
        assert names, rel
        assert {n[1] for n in names} <= set(docs.BLOCKS)


def test_a_changed_verdict_makes_a_block_stale():
    claims, meta = docs._load(ROOT)
    text = (ROOT / "docs/full-run/README.md").read_text(encoding="utf-8")
    assert docs.render_blocks(text, claims, meta) == text
    row = claims["claims"]["1"][0]
    row["label"] = "differs" if row["label"] != "differs" else "agrees"
    assert docs.render_blocks(text, claims, meta) != text
    with pytest.raises(ValueError, match="not one of"):
        docs.render_blocks("<!-- generated: nope -->\n<!-- end generated -->", claims, meta)

"""benchmarks/estimator_cost.py: the docs block is the one its saved results give, and the
saved results are complete."""

import json
from pathlib import Path

import pytest
from estimator_cost import DEFAULT_ESTIMATORS, END, START, TARGET_MS, main, markdown

ROOT = Path(__file__).resolve().parents[1]


def _report() -> dict:
    return json.loads((ROOT / "benchmarks" / "results" / "estimator_cost.json").read_text())


def test_the_docs_block_is_the_saved_results():
    text = (ROOT / "docs" / "estimators.md").read_text()
    block = text.split(START, 1)[1].split(END, 1)[0].strip()
    assert block == markdown(_report()).strip()


def test_the_saved_results_cover_every_estimator_and_say_whether_the_target_is_met():
    report = _report()
    assert list(report["summary"]) == DEFAULT_ESTIMATORS and report["target_ms_per_range"] == TARGET_MS
    assert len(report["recordings"]) == 5
    rec = report["summary"]["recommended"]
    assert report["recommended_meets_target"] == (rec["median_ms_per_range"] <= TARGET_MS)
    for row in report["recordings"]:
        e = row["estimators"]
        assert e["paper"]["relative_to_paper"] == 1.0
        assert abs(e["recommended"]["relative_to_paper"] * e["paper"]["ms_per_range"]
                   - e["recommended"]["ms_per_range"]) < 0.01 * e["recommended"]["ms_per_range"] + 1e-4


def test_markdown_lists_each_recording_and_the_median():
    report = _report()
    lines = markdown(report).splitlines()
    assert sum(line.startswith("| ") for line in lines) == 1 + len(report["recordings"]) + 1  # header, rows, median
    assert any(line.startswith("| median |") for line in lines)


@pytest.mark.parametrize("content", [None, "not json", '{"benchmark": "estimator_cost"}'])
def test_from_json_of_a_missing_or_foreign_file_is_one_clear_error(tmp_path, capsys, content):
    saved = tmp_path / "saved.json"
    if content is not None:
        saved.write_text(content)
    doc = tmp_path / "page.md"
    doc.write_text(f"{START}\n{END}\n")
    with pytest.raises(SystemExit) as exc:
        main(["--from-json", str(saved), "--update-doc", str(doc)])
    assert exc.value.code == 2
    assert "not a saved report of this script" in capsys.readouterr().err
    assert doc.read_text() == f"{START}\n{END}\n"  # the page is left as it was

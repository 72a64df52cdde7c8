"""The leave-one-dataset-out protocol of benchmarks/realdata.py (pure bookkeeping, no data needed)."""

import pytest
from realdata import BASELINE_NAME, lodo_table

from rangedock.replay import BATCH_FIT_NAME


def _case(dataset, errors):
    res = {name: {"median_error_second_half_m": e, "final_error_m": e, "diverged": e is None or e > 10,
                  "cpu_ms_per_range": 0.05}
           for name, e in errors.items()}
    return {"dataset": dataset, "recording": dataset, "anchor": 1, "n_ranges": 100, "results": res}


def test_the_held_out_dataset_never_chooses_its_own_configuration():
    # "a" is best on dataset X, "b" on Y and Z: X held out must choose by Y and Z ("b"), and
    # Y held out by X and Z (a tie 1 : 1, broken by the order of the candidates: "a").
    cases = [
        _case("X", {"recommended[a]": 1.0, "recommended[b]": 3.0, BATCH_FIT_NAME: 1.0, BASELINE_NAME: 2.0}),
        _case("Y", {"recommended[a]": 2.0, "recommended[b]": 1.0, BATCH_FIT_NAME: 1.0, BASELINE_NAME: 2.0}),
        _case("Z", {"recommended[a]": 2.0, "recommended[b]": 1.0, BATCH_FIT_NAME: 1.0, BASELINE_NAME: 2.0}),
        _case("rcv-5", {"recommended[a]": 9.0, "recommended[b]": 0.1, BATCH_FIT_NAME: 1.0, BASELINE_NAME: 2.0}),
    ]
    rows = {r["held_out"]: r for r in lodo_table(cases, [], ["a", "b"])}
    assert rows["X"]["chosen"] == "b" and rows["X"]["recommended"]["median_m"] == 3.0
    assert rows["X"]["tuned_on"] == ["Y", "Z"]  # the low-excitation case is never a tuning set
    assert rows["Y"]["chosen"] == "a"
    assert rows["rcv-5"]["low_excitation"] and "rcv-5" not in rows["Z"]["tuned_on"]
    assert rows["X"]["ratio_recommended_to_batch_fit"] == pytest.approx(3.0)
    assert rows["X"]["window"]["median_m"] == 2.0


def test_a_diverged_case_counts_as_infinite_error():
    cases = [_case("X", {"recommended[a]": None, BATCH_FIT_NAME: 1.0, BASELINE_NAME: 2.0}),
             _case("Y", {"recommended[a]": 1.0, BATCH_FIT_NAME: 1.0, BASELINE_NAME: 2.0})]
    rows = {r["held_out"]: r for r in lodo_table(cases, [], ["a"])}
    assert rows["X"]["recommended"]["worst_m"] is None and rows["X"]["recommended"]["diverged"] == 1

"""The old import paths of the layout refactor still work for one release, with a DeprecationWarning."""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest

import rangedock
import rangedock.estimators as estimators
import rangedock.estimators.lsq as lsq
import rangedock.replay as replay

# old module -> {name: the object it must give}
MOVED = {
    "rangedock.estimator": {
        "Estimator": estimators.Estimator,
        "EstimatorUpdate": estimators.EstimatorUpdate,
        "PaperEstimator": estimators.PaperEstimator,
        "regression_target": estimators.regression_target,
        "estimator_update": estimators.estimator_update,
        "project_onto_ball": estimators.project_onto_ball,
        "lyapunov": estimators.lyapunov,
        "lyapunov_series": estimators.lyapunov_series,
    },
    "rangedock.analysis.replay": {
        name: getattr(replay, name)
        for name in (
            "replay", "prepare_replay", "replay_params", "ReplayInputs",
            "ReplayResult", "ReplaySummary", "result_from_estimates", "replay_batch_fit", "BATCH_FIT_NAME",
            "DIVERGENCE_THRESHOLD_M",
        )
    },
    "rangedock.analysis.batch_fit": {
        "fit_landmark": lsq.fit_landmark,
        "BatchFit": lsq.BatchFit,
        "replay_batch_fit": replay.replay_batch_fit,
    },
}


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_path_warns_and_gives_the_same_objects(old: str) -> None:
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"{old} moved"):
        module = importlib.import_module(old)
    for name, obj in MOVED[old].items():
        assert getattr(module, name) is obj, name
    assert set(module.__all__) == set(MOVED[old])


def test_the_documented_homes_do_not_warn() -> None:
    """rangedock and rangedock.estimators import from the new homes, not through the shims."""
    src = Path(rangedock.__file__).resolve().parents[1]
    code = (
        "import rangedock, rangedock.estimators, rangedock.replay, rangedock.cli, rangedock.analysis, "
        "rangedock.plotting.replay, rangedock.sim"
    )
    subprocess.run(
        [sys.executable, "-W", "error::DeprecationWarning", "-c", code], check=True, env={"PYTHONPATH": str(src)}
    )
    assert rangedock.PaperEstimator is estimators.PaperEstimator
    assert rangedock.Estimator is estimators.Estimator
    assert rangedock.lyapunov is estimators.lyapunov and rangedock.estimator_update is estimators.estimator_update
    assert estimators.fit_landmark is lsq.fit_landmark and estimators.BatchFit is lsq.BatchFit

from types import SimpleNamespace

import numpy as np
import pandas as pd
import xarray as xr

from palpate.analysis.report import _loo_note


def _elpd(loo_i, pareto_k):
    dims = ["threshold", "run"]
    return SimpleNamespace(loo_i=xr.DataArray(np.asarray(loo_i), dims=dims),
                           pareto_k=xr.DataArray(np.asarray(pareto_k), dims=dims),
                           good_k=0.67, n_samples=1000)  # fmt: skip


def test_the_loo_note_says_what_the_runs_of_uncertain_terms_count():
    """The lead of LOO's choice over the runner-up, and how much of it rests on runs whose
    Pareto k is above ArviZ's bound in either candidate."""
    chosen = _elpd([[-1.0, -2.0], [-3.0, -4.0]], [[0.1, 0.9], [0.2, 0.3]])
    runner = _elpd([[-2.0, -1.5], [-5.0, -4.5]], [[0.1, 0.2], [0.8, 0.3]])
    loo = pd.DataFrame({"elpd_diff": [0.0, 3.0], "dse": [0.0, 1.2]}, index=["a", "b"])
    fit = SimpleNamespace(chosen="a", loo=loo, pointwise={"a": chosen, "b": runner})
    note = _loo_note(fit)
    assert '"a" leads "b" by 3.0 nats (standard error 1.2)' in note
    assert "Pareto k above 0.67 (ArviZ's bound at 1000 draws)" in note
    # runs (0, 1) and (1, 0) are marked: -0.5 + 2.0 of the lead's 3.0
    assert "Of these two candidates' 4 runs, 2 are so marked" in note
    assert "they count +1.5 nats towards the lead (1.5 without them)" in note
    calm = _elpd([[-1.0, -2.0], [-3.0, -4.0]], np.zeros((2, 2)))
    fit = SimpleNamespace(chosen="a", loo=loo, pointwise={"a": calm, "b": calm})
    assert "No run of these two candidates is so marked." in _loo_note(fit)

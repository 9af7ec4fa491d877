"""exoadapt.io.without_non_finite: what a JSON report writes for an undefined number."""

import json
import math

import numpy as np

from exoadapt.io import without_non_finite


def test_every_nan_or_infinite_float_becomes_null_at_any_depth():
    document = {
        "rms": np.float64("nan"),
        "bounds": (1.5, math.inf),
        "rows": [{"low": -math.inf, "count": 3, "name": "cam01"}],
        "ok": 0.25,
    }
    cleaned = without_non_finite(document)
    assert cleaned == {
        "rms": None,
        "bounds": [1.5, None],
        "rows": [{"low": None, "count": 3, "name": "cam01"}],
        "ok": 0.25,
    }
    json.dumps(cleaned, allow_nan=False)  # strict JSON now
    assert math.isnan(document["rms"])  # the input is left as it was

#!/usr/bin/env python3
"""The sample-complexity slope fitter (experiments/plot/sample_complexity.py: least squares on
log-log data, stratified bootstrap 95% interval) on synthetic data with a known slope:
err = 0.7 n^b exp(0.3 z), z ~ N(0, 1), n = 2^7..2^14, 20 repetitions (the sweeps' layout).

Checks: (1) on 40 independent data sets the interval covers the true slope at least 34 times
(the nominal 95% gives 38 on average; P(<= 33 covered | 95%) ~ 0.3%); (2) the median of the 40
estimates is within 0.01 of the truth (the slope's standard error is 0.3 / sqrt(160 var(log n))
~ 0.0093 per data set, so ~0.0015 for the median of 40: 0.01 is a wide margin); (3) a data set
with slope -0.25 gives an interval that excludes -0.4 (the fitter can tell the rates apart).
Usage: slope_fit_test.py SOURCE_DIR
"""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(sys.argv[1], "experiments", "plot"))
import sample_complexity  # noqa: E402


def synthetic(slope, seed):
    rng = np.random.default_rng(seed)
    n = np.repeat(2.0 ** np.arange(7, 15), 20)
    return n, 0.7 * n ** slope * np.exp(0.3 * rng.standard_normal(n.size))


def main():
    truth = -0.4
    covered, estimates = 0, []
    for seed in range(40):
        b, low, high, _ = sample_complexity.fit_slope(*synthetic(truth, seed), bootstrap=500, seed=seed)
        assert low <= b <= high, (b, low, high)
        covered += low <= truth <= high
        estimates.append(b)
    print(f"coverage {covered}/40, median estimate {np.median(estimates):.4f}")
    assert covered >= 34, covered
    assert abs(np.median(estimates) - truth) < 0.01, np.median(estimates)
    b, low, high, _ = sample_complexity.fit_slope(*synthetic(-0.25, 99), bootstrap=500)
    print(f"slope -0.25 data: {b:.3f} ({low:.3f}, {high:.3f})")
    assert high < -0.2 and low > -0.3 and not (low <= truth <= high)
    try:
        sample_complexity.fit_slope([100, 100], [1.0, 2.0])
        raise AssertionError("one distinct n must be refused")
    except ValueError:
        pass
    print("ok")


if __name__ == "__main__":
    main()

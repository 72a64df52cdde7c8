"""The statistical constants of the robust fits, defined once.

The Python estimators (:mod:`.lsq`, :mod:`.window`, :mod:`.info` and its collaborators) and their
compiled twins (:mod:`.compiled`) read them from here, so a twin cannot drift from its original
by a constant typed twice. Each is a textbook value or a property of the method, not a tuning of
one data set.
"""

from __future__ import annotations

__all__ = [
    "HUBER",
    "OUTLIER_THRESHOLD",
    "MAD_TO_SIGMA",
    "MAX_REFUSED",
    "RESOLUTION",
    "CV_WINDOWS",
    "CV_EVERY",
    "CV_STATIC_EVERY",
]

#: Huber's threshold in robust scales: 95 % efficiency at the Gaussian (Huber 1964).
HUBER = 1.345
#: Residuals beyond this many robust scales are outliers (weight 0).
OUTLIER_THRESHOLD = 4.0
#: The median absolute deviation of a Gaussian times this is its standard deviation (1 / Phi^-1(3/4)).
MAD_TO_SIGMA = 1.4826
#: Readings the fit refuses in a row before it lets one through (as the innovation gate does).
MAX_REFUSED = 10
#: Residuals whose RMS is below this many ``scale_floor`` are the arithmetic's rounding, not noise
#: (:func:`~rangedock.estimators.info.effective_count`): 1e-4 of the 1 cm quantisation, a micrometre.
RESOLUTION = 1e-4
#: The constant-velocity windows of ``recommended``, in units of its ``compare_time``.
CV_WINDOWS = (1.0, 2.0, 4.0)
#: While the landmark moves, the windows are re-solved every this many ``compare_time``.
CV_EVERY = 0.1
#: While it is static, window i is re-solved once per this many times its own length (one solve
#: per reading at most).
CV_STATIC_EVERY = 1.0

"""Where each compiled core keeps its settings and its state in the flat float64 arrays.

One world's estimator is two arrays, ``settings`` (written once by
:func:`~rangedock.estimators.compiled.layout` from the Python estimator's public attributes) and
``state`` (owned by the caller, one per world); these offsets name their slots. The
``recommended`` core holds its EKF fallback's settings and state as blocks of its own arrays
(``_I_EKF``, ``_I_FB``), and its stored readings after its state (``_I_DATA``).
"""

from __future__ import annotations

# -- paper: settings ------------------------------------------------------------------------
_P_MATRIX = 0  # 1: Gamma is a matrix (at _P_G, m x m row-major); 0: scalar at _P_GAIN
_P_GAIN = 1
_P_STEP2 = 2
_P_PROJECT = 3
_P_G = 4
_P_SETTINGS = _P_G + 9
# paper state: q_hat at 0..m-1
_P_STATE = 3

# -- ekf: settings (offsets from the ekf block) ---------------------------------------------
_E_PERIOD = 0
_E_DRIFT = 1
_E_DRIFT_STD = 2
_E_IVS = 3
_E_BIAS_STD = 4
_E_IBS = 5
_E_INIT_STD = 6  # nan: None
_E_SWITCH = 7
_E_BMIN = 8
_E_MAXV = 9  # nan: None
_E_GATE = 10
_E_SIGMAS = 11
_E_MAXC = 12
_E_EBIAS = 13
_E_PROJECT = 14
_E_RSTD = 15
_E_OSTD = 16
_E_IBIAS = 17
_E_SETTINGS = 18
# ekf state
_NX = 7  # the largest n = 2 m + 1; P is stored _NX x _NX
_EQ = 0
_EB = 3
_EV = 4
_EP = 7
_ELIN = _EP + _NX * _NX
_EGCONS = _ELIN + 1
_EGREF = _ELIN + 2
_EGFORCED = _ELIN + 3
_EREANCH = _ELIN + 4
_E_STATE = _ELIN + 5

# -- recommended: settings ----------------------------------------------------------------
_I_PERIOD = 0
_I_RSTD = 1
_I_REFIT = 2
_I_RESTART = 3
_I_CTIME = 4
_I_CLIP = 5
_I_EBIAS = 6
_I_TDRIFT = 7
_I_MAXR = 8
_I_FLOOR = 9
_I_CRIT = 10  # 0 aic, 1 bic
_I_BSTD = 11
_I_ROWS = 12
_I_EKF = 13  # the fallback's settings start here
_I_SETTINGS = _I_EKF + _E_SETTINGS
# recommended state: scalars, then the fallback's state, then X (rows x m), R, T
_N = 0
_XLAST = 1
_TLAST = 4
_PP = 5
_BB = 8
_OFF = 9
_BOFF = 12
_WOTHER = 13
_HASPB = 14
_PB = 15
_BBB = 18
_HASPNB = 19
_PNB = 20
_K = 23
_HASP = 24
_PM = 25  # (J'WJ + bias prior)^-1, 4 x 4
_S = 41
_WITHB = 42
_MODEL = 43  # 0 static, 1 static+bias, 2 moving
_AMBIG = 44
_NORMAL = 45
_CENTRE = 48
_MOVING = 51
_NEFF = 52
_NSOLVED = 53
_NRESTART = 54
_USEFIT = 55
_SOLVED = 56
_WORST = 57
_ERRFIT = 58
_ERRFB = 59
_CMPREADY = 60
_FBDISP = 61
_FBSTEPS = 64
_FBPREV = 65
_FBSINCE = 66
_FBINT = 67
_REFUSED = 68
_PYCAP = 69
_TAU = 70  # n / n_eff of the last solve (the bias prior's weight)
# the constant-velocity fits, one block of _CVW per window of constants.CV_WINDOWS
_CVDUE = 71
_CVBEST = 72
_CVPUB = 73  # the published estimate is the chosen window's
_CV = 74
_CVP = 0  # landmark at the solve time (3)
_CVV = 3  # velocity (3)
_CVB = 6
_CVT = 7  # solve time
_CVWORST = 8
_CVHAS = 9
_CVERR = 10
_CVRDY = 11  # has predicted a reading since it was first fitted
_CVTRY = 12  # while static: when it was last solved or tried
_CVW = 13
_NCV = 3
_I_FB = _CV + _NCV * _CVW  # the fallback's state
_I_DATA = _I_FB + _E_STATE

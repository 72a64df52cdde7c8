"""Where each compiled core keeps its settings and its state in the flat float64 arrays.

One world's estimator is two arrays, ``settings`` (written once by
:func:`~rangedock.estimators.compiled.layout` from the Python estimator's public attributes) and
``state`` (owned by the caller, one per world); these offsets name their slots. The
``recommended`` core holds its EKF fallback's settings and state as blocks of its own arrays
(``I_EKF``, ``I_FB``), and its stored readings after its state (``I_DATA``).
"""

from __future__ import annotations

# -- paper: settings ------------------------------------------------------------------------
P_MATRIX = 0  # 1: Gamma is a matrix (at P_G, m x m row-major); 0: scalar at P_GAIN
P_GAIN = 1
P_STEP2 = 2
P_PROJECT = 3
P_G = 4
P_SETTINGS = P_G + 9
# paper state: q_hat at 0..m-1
P_STATE = 3

# -- ekf: settings (offsets from the ekf block) ---------------------------------------------
E_PERIOD = 0
E_DRIFT = 1
E_DRIFT_STD = 2
E_IVS = 3
E_BIAS_STD = 4
E_IBS = 5
E_INIT_STD = 6  # nan: None
E_SWITCH = 7
E_BMIN = 8
E_MAXV = 9  # nan: None
E_GATE = 10
E_SIGMAS = 11
E_MAXC = 12
E_EBIAS = 13
E_PROJECT = 14
E_RSTD = 15
E_OSTD = 16
E_IBIAS = 17
E_SETTINGS = 18
# ekf state
NX = 7  # the largest n = 2 m + 1; P is stored NX x NX
EQ = 0
EB = 3
EV = 4
EP = 7
ELIN = EP + NX * NX
EGCONS = ELIN + 1
EGREF = ELIN + 2
EGFORCED = ELIN + 3
EREANCH = ELIN + 4
E_STATE = ELIN + 5

# -- recommended: settings ----------------------------------------------------------------
I_PERIOD = 0
I_RSTD = 1
I_REFIT = 2
I_RESTART = 3
I_CTIME = 4
I_CLIP = 5
I_EBIAS = 6
I_TDRIFT = 7
I_MAXR = 8
I_FLOOR = 9
I_CRIT = 10  # 0 aic, 1 bic
I_BSTD = 11
I_ROWS = 12
I_EKF = 13  # the fallback's settings start here
I_SETTINGS = I_EKF + E_SETTINGS
# recommended state: scalars, then the fallback's state, then X (rows x m), R, T
N = 0
XLAST = 1
TLAST = 4
PP = 5
BB = 8
OFF = 9
BOFF = 12
WOTHER = 13
HASPB = 14
PB = 15
BBB = 18
HASPNB = 19
PNB = 20
K = 23
HASP = 24
PM = 25  # (J'WJ + bias prior)^-1, 4 x 4
S = 41
WITHB = 42
MODEL = 43  # 0 static, 1 static+bias, 2 moving
AMBIG = 44
NORMAL = 45
CENTRE = 48
MOVING = 51
NEFF = 52
NSOLVED = 53
NRESTART = 54
USEFIT = 55
SOLVED = 56
WORST = 57
ERRFIT = 58
ERRFB = 59
CMPREADY = 60
FBDISP = 61
FBSTEPS = 64
FBPREV = 65
FBSINCE = 66
FBINT = 67
REFUSED = 68
PYCAP = 69
TAU = 70  # n / n_eff of the last solve (the bias prior's weight)
# the constant-velocity fits, one block of CVW per window of constants.CV_WINDOWS
CVDUE = 71
CVBEST = 72
CVPUB = 73  # the published estimate is the chosen window's
CV = 74
CVP = 0  # landmark at the solve time (3)
CVV = 3  # velocity (3)
CVB = 6
CVT = 7  # solve time
CVWORST = 8
CVHAS = 9
CVERR = 10
CVRDY = 11  # has predicted a reading since it was first fitted
CVTRY = 12  # while static: when it was last solved or tried
CVW = 13
NCV = 3
I_FB = CV + NCV * CVW  # the fallback's state
I_DATA = I_FB + E_STATE

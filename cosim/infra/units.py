"""Named unit constants and conversions. SI and radians everywhere inside cosim."""

import math

FT_PER_M = 1.0 / 0.3048  # exact: 1 ft = 0.3048 m
M_PER_FT = 0.3048
KG_PER_LBM = 0.45359237  # exact definition of the avoirdupois pound
LBM_PER_KG = 1.0 / KG_PER_LBM
N_PER_LBF = 4.4482216152605  # exact: lbf = lbm * g0
LBF_PER_N = 1.0 / N_PER_LBF
SLUGFT2_PER_KGM2 = 1.0 / 1.3558179483314  # 1 slug ft^2 = 1.3558179483314 kg m^2
G0_MPS2 = 9.80665  # standard gravity
DEG_PER_RAD = 180.0 / math.pi
RAD_PER_DEG = math.pi / 180.0


def deg2rad(angle_deg):
    """Degrees to radians (works on scalars and numpy arrays)."""
    return angle_deg * RAD_PER_DEG


def rad2deg(angle_rad):
    """Radians to degrees (works on scalars and numpy arrays)."""
    return angle_rad * DEG_PER_RAD


#: Tolerance when comparing times (seconds) that are sums of decimal inputs: a step, a fault onset
# or : an end at time t is taken at the first sample >= t - TIME_EPS_S. 1e-9 s is far below any
# period : (>= 1/1200 s) and far above the round-off of summing a run's periods (~1e-12 s over an
# hour).
TIME_EPS_S = 1e-9

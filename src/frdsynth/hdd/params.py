"""Every number of the IEEJ dual-stage HDD benchmark (shared/benchmark/SPEC.md), as constants; the plant
cases built of them are :mod:`.plants`'.

Units: seconds, hertz, metres unless a name says otherwise (``_NM``: nanometres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# ---------------------------------------------------------------- timing (SPEC section 1)
RPM_HZ = 120.0
SECTORS = 420
TS = 1.0 / (RPM_HZ * SECTORS)  # controller sampling time, s (19.841 us)
MR_F = 2  # multi-rate filters run at TS / MR_F
MR_P = 20  # plants emulated at TS / MR_P
TS_FILTER = TS / MR_F
TS_FAST = TS / MR_P

# ---------------------------------------------------------------- VCM plant (SPEC section 2)
VCM_KP = 3.7976e7
VCM_FREQ_HZ = np.array([0, 5300, 6100, 6500, 8050, 9600, 14800, 17400, 21000, 26000, 26600, 29000,
                        32200, 38300, 43300, 44800], dtype=float)
VCM_KAPPA = np.array([1, -1.0, 0.1, -0.1, 0.04, -0.7, -0.2, -1.0, 3.0, -3.2, 2.1, -1.5, 2.0, -0.2,
                      0.3, -0.5])
VCM_ZETA = np.array([0, 0.02, 0.04, 0.02, 0.01, 0.03, 0.01, 0.02, 0.02, 0.012, 0.007, 0.01, 0.03,
                     0.01, 0.01, 0.01])

# ---------------------------------------------------------------- PZT plant (SPEC section 3)
PZT_FREQ_HZ = np.array([14800, 21500, 28000, 40200, 42050, 44400, 46500, 100000], dtype=float)
PZT_KAPPA = np.array([-0.005, -0.01, -0.1, 0.8, 0.3, -0.25, 0.3, 10.0])
PZT_ZETA = np.array([0.025, 0.03, 0.05, 0.008, 0.008, 0.01, 0.02, 0.3])
PZT_STROKE_LIMIT_NM = 50.0


@dataclass(frozen=True)
class Temperature:
    """Scaling of every resonance (not the VCM rigid body) at one temperature (SPEC section 4)."""

    name: str
    vcm_freq: float
    vcm_zeta: float
    pzt_freq: float
    pzt_zeta: float


TEMPERATURES = {
    "LT": Temperature("LT", 1.04, 0.8, 1.06, 0.8),
    "RT": Temperature("RT", 1.0, 1.0, 1.0, 1.0),
    "HT": Temperature("HT", 0.96, 1.2, 0.94, 1.2),
}


# ---------------------------------------------------------------- multi-rate filters (SPEC section 5)
# notches (f Hz, zeta of the zeros, zeta of the poles), at TS_FILTER
FMV_NOTCHES = ((5650, 0.02, 0.09), (8000, 0.01, 0.02), (14800, 0.01, 0.03), (17400, 0.01, 0.05),
               (21000, 0.01, 0.15), (26000, 0.01, 0.05), (26600, 0.01, 0.05), (29000, 0.01, 0.05),
               (32200, 0.01, 0.10), (38300, 0.01, 0.05), (43300, 0.01, 0.05), (44800, 0.01, 0.05))
FMP_NOTCHES = ((15000, 0.03, 0.1), (21500, 0.03, 0.1), (29000, 0.05, 0.2), (40000, 0.02, 0.5),
               (43000, 0.05, 0.3))

# ---------------------------------------------------------------- example controllers (SPEC section 6)
CDV_GAIN = 4.036706334837696
CDV_POLES = (1.0, -0.937823693322029, 0.203821656050954, 0.608881758992992, 0.70280454220616,
             0.262895317317147 + 0.324766913884294j, 0.262895317317147 - 0.324766913884294j,
             0.562045061399911 + 0.209486816477682j, 0.562045061399911 - 0.209486816477682j)
CDV_ZEROS = (-0.885763717972697, 0.102410972890622, 0.650256464480328, 0.951346540041261,
             0.9876105896298,
             -0.114667505391955 + 0.518204836478682j, -0.114667505391955 - 0.518204836478682j,
             0.597704540743167 + 0.444540350386116j, 0.597704540743167 - 0.444540350386116j)
CDP_GAIN = 0.7514138498228119
CDP_POLES = (-0.937823693322029,
             0.262895317317152 + 0.324766913884293j, 0.262895317317152 - 0.324766913884293j,
             0.562045061399869 + 0.209486816477626j, 0.562045061399869 - 0.209486816477626j)
CDP_ZEROS = (-0.9967965755429036,
             1.456868508000803e-06 + 1.464651011616856e-06j, 1.456868508000803e-06 - 1.464651011616856e-06j,
             0.5301560279299460 + 0.4831975117169814j, 0.5301560279299460 - 0.4831975117169814j)

# ---------------------------------------------------------------- disturbances (SPEC section 7)
SIM_DURATION = 1.1  # s
N_FAST = int(round(SIM_DURATION / TS_FAST)) + 1  # 1,108,801 noise samples, one per fast step
DF_SEED = 1
DF_GAIN = 3e-10
DF_LEAD_HZ = (50.0, 3.0)  # (s + 2 pi 50) / (s + 2 pi 3)
DF_NOTCH = (2000.0, 20.0, 250.0, 0.1)  # (f_num Hz, zeta_num, f_den Hz, zeta_den)
DP_SEEDS = tuple(range(2, 15))
DP_FILTERS = ((0.6, 0.008, 2200), (0.3, 0.005, 2937), (1, 0.005, 3300), (0.5, 0.005, 3545),
              (0.3, 0.002, 3980), (1, 0.01, 4220), (1, 0.008, 4380), (0.5, 0.002, 5072),
              (2, 0.003, 5370), (15, 0.04, 5850), (10, 0.008, 6660), (1.5, 0.003, 7670),
              (2.5, 0.07, 9200))  # (g, zeta, f Hz)
RRO_HARMONICS = 209
RRO_AMPLITUDE_NM = 0.05
RRO_VARIANCE_NM2 = RRO_HARMONICS * RRO_AMPLITUDE_NM**2 / 2  # 0.26125 nm^2
RRO_FILE_SCALE = 0.5e-10  # m per unit of Data_RRO.txt

# ---------------------------------------------------------------- evaluation (SPEC section 8)
TRACK_PITCH = 5.2697e-8  # m
N_SKIP_FAST = int(round(0.1 / TS_FAST))  # 100,800 fast samples dropped
N_WINDOW_FAST = MR_P * SECTORS * 120  # 1,008,000 fast samples kept (120 revolutions)

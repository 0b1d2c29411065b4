"""Physical and system constants (SI units).

Values follow the interface specifications (IS-GPS-200, BDS-SIS-ICD, Galileo
OS-SIS-ICD, GLONASS ICD) and RTKLIB's ``rtklib.h`` so that cross-checks against
RTKLIB agree to the last digit.
"""

SPEED_OF_LIGHT_MPS = 299792458.0
OMEGA_EARTH_RADPS = 7.2921151467e-5  # WGS-84 / GPS Earth rotation rate [rad/s]

# Gravitational constants mu [m^3/s^2] per system
MU_GPS = 3.9860050e14
MU_GAL = 3.986004418e14
MU_BDS = 3.986004418e14
MU_GLO = 3.9860044e14

OMEGA_EARTH_BDS_RADPS = 7.292115e-5  # CGCS2000 rotation rate [rad/s]
OMEGA_EARTH_GLO_RADPS = 7.292115e-5  # PZ-90 rotation rate [rad/s]

# GPS time of the BeiDou epoch offset: BDT = GPST - 14 s
BDT_MINUS_GPST_S = -14.0
SECONDS_PER_WEEK = 604800.0

# Carrier frequencies [Hz]
FREQ_L1_HZ = 1575.42e6
FREQ_L2_HZ = 1227.60e6
FREQ_L5_HZ = 1176.45e6
FREQ_B1I_HZ = 1561.098e6
FREQ_G1_BASE_HZ = 1602.0e6
FREQ_G1_STEP_HZ = 0.5625e6

SYSTEMS = ("G", "C", "E", "R", "J")

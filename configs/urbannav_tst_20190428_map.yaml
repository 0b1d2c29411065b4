# UrbanNav-HK 2019-04-28 TST drive with the building model of the blocks inside the loop
# (../shared/data/urbannav-hk-tst-buildings/README.md): plain and map-aided methods in one run.
# Same drive and estimator settings as urbannav_tst_20190428.yaml.
dataset: urbannav-hk-tst-20190428
kind: rinex
data:
  obs: ${data_dir}/urbannav-hk-tst-20190428/COM3_190428_124409.obs
  nav:
    - ${data_dir}/urbannav-hk-tst-20190428/hksc1180.19n
    - ${data_dir}/urbannav-hk-tst-20190428/hksc1180.19b
  truth: ${data_dir}/urbannav-hk-tst-20190428/groundTruth_TST.csv
  truth_format: auto
  truth_tolerance_s: 0.1
  tow_start: 46701
  tow_end: 47185
gnss:
  systems: [G, C]
  elev_mask_deg: 15.0
  iono: klobuchar
  tropo: saastamoinen
  weights:
    model: eq12
# _ne: rows the map calls NLOS at the estimator's own linearisation point are left out
# (fgnlos.nlos.map_methods), kept with an inflated sigma; methods without _ne/_nc ignore the map.
# (fgo_window_nc_tdcp_cauchy, mirrored-satellite factors off map facades, also runs: --set methods=...)
methods: [wls, wls_ne, fgo_window_cauchy, fgo_window_ne_cauchy, fgo_window_tdcp_cauchy, fgo_window_ne_tdcp_cauchy]
graph:
  lag_s: 10.0
map:
  buildings: ${data_dir}/urbannav-hk-tst-buildings/demo_HK_TST_fix.kml
  height_datum: msl          # KML altitudeMode absolute = above mean sea level; EGM2008 makes it ellipsoidal
  # Street level under the antenna, MSL: the SPAN antenna's median ellipsoidal height on this drive
  # (6.9 m) + the EGM2008 separation here (2.2 m) - the antenna's 2 m above the road. A datum taken
  # from the truth (as the map's README allows), not a fitted threshold: the candidate positions of
  # the NLOS test stand at ground + antenna (a GNSS height in this canyon is 15-50 m off).
  ground_height_m: 7.0
  antenna_height_m: 2.0
  # the candidate rule and the LOS/NLOS mixture of fgnlos.nlos.map_methods, at their argued defaults
  radius_m: 10.0
  step_m: 2.0
  model: mixture
  nlos_action: inflate       # NLOS rows kept with sigma x inflate_factor (10) under the kernel

# UrbanNav-HK 2019-04-28 Tsim Sha Tsui drive: u-blox M8T GPS+BeiDou against SPAN-CPT truth.
# Data is read from the shared data folder (${data_dir}, override with FGNLOS_DATA).
dataset: urbannav-hk-tst-20190428
kind: rinex
data:
  obs: ${data_dir}/urbannav-hk-tst-20190428/COM3_190428_124409.obs
  nav:
    - ${data_dir}/urbannav-hk-tst-20190428/hksc1180.19n
    - ${data_dir}/urbannav-hk-tst-20190428/hksc1180.19b
  truth: ${data_dir}/urbannav-hk-tst-20190428/groundTruth_TST.csv
  truth_format: auto
  truth_tolerance_s: 0.1   # epochs at x.997 s match truth at whole seconds (0.003 s away)
  tow_start: 46701
  tow_end: 47185
gnss:
  systems: [G, C]
  elev_mask_deg: 15.0
  iono: klobuchar
  tropo: saastamoinen
  weights:
    model: eq12
# wls: the paper's snapshot (eq. 11-12); fgo_snapshot reproduces it to 1 mm in GTSAM;
# the sliding window (10 s lag, constant-velocity + clock + Doppler factors) with robust kernels
# at textbook 95%-efficiency thresholds in measurement sigmas (not tuned on this drive);
# fgo_batch_gnc: the whole drive, graduated non-convexity; _tdcp: time-differenced carrier phase added.
methods: [wls, fgo_snapshot, fgo_window, fgo_window_huber, fgo_window_cauchy, fgo_batch_gnc, fgo_window_tdcp_cauchy, fgo_batch_tdcp_gnc]
graph:
  lag_s: 10.0

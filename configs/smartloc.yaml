# A drive in the libRSF/smartLoc text format (TU Chemnitz smartLoc, Chemnitz City,
# libRSF's UrbanNav conversion): pseudoranges already corrected, satellite positions given.
# Point it at a drive with
#   fgnlos run configs/smartloc.yaml --set data.input=X_Input.txt --set data.truth=X_GT.txt
# Variances come from the file (no weighting model); elevations too.
dataset: smartloc
kind: smartloc
data:
  input: null           # the *_Input.txt file (pseudorange3 / odom3 lines)
  truth: null           # the *_GT.txt file (point3 lines, ECEF)
  truth_tolerance_s: 0.05   # truth stamps are the same clock as the measurements
gnss:
  systems: [G, R, E, C]
  elev_mask_deg: 0.0     # the published results use every given pseudorange
  cn0_mask_dbhz: 0.0
methods: [wls, fgo_window, fgo_batch]
graph:
  # odom3 lines (forward speed, yaw rate) as between-epoch factors of fgo_window / fgo_batch,
  # as the published results on these datasets use them (fgnlos/io/odometry.py);
  # --set graph.odometry=false for GNSS only. Tuning keys: graph.odometry_<name> (OdometryParams).
  odometry: true

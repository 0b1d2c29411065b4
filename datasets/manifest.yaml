# Real data fgnlos is developed and tested on. The files live beside the checkout in
# ../shared/data/ (or $FGNLOS_DATA) and are never committed; this manifest pins their
# contents so that a test notices when a different version is in place.
# Licence: UrbanNav, CC BY-NC-SA 4.0 (Hsu et al., ION GNSS+ 2021).
urbannav-hk-tst-20190428:
  description: UrbanNav-HK-Data20190428, Tsim Sha Tsui, u-blox M8T GPS+BeiDou 1 Hz, SPAN-CPT truth (TOW 46701-47185)
  config: configs/urbannav_tst_20190428.yaml
  files:
    COM3_190428_124409.obs: {bytes: 1908368, sha256: d435f82b94934510d47fbac33f32a9c7e6d472b0d8a77fa52117335345695400}
    hksc1180.19n: {bytes: 126000, sha256: cff425a8893140012b353f97d73629e094b14e931cc643eea43483b34a6c20b2}
    hksc1180.19b: {bytes: 234082, sha256: e761b5f418863b74f0f7d9a925abb227ebb003f37c0c1d8f438a12e86e1d2a7b}
    groundTruth_TST.csv: {bytes: 22912, sha256: 8bf8602437f297f7c49b4141f2d9ce621c1706c48d3c72ccde99f64b41e5e4e7}
    extrinsic.yaml: {bytes: 1135, sha256: 2e189fde867e8e467c2d2d0499bda793fd94a836510826a80ceae353769c8061}
urbannav-hk-lidar-frames:
  description: real Velodyne HDL-32E frames from a Hong Kong street (a full scan and a pillar/car crop)
  files:
    2.pcd: {bytes: 2233692, sha256: 7b225ed4869849ba5984128f166e374d789d41c2dcd2fde3357a7eaed28d8d1d}
    2_pillar_car.pcd: {bytes: 34752, sha256: c1de350925910f74c503eacfba7575a632a61ba086e28e280a09af5369fbabb9}

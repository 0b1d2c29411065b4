# LiDAR + a realistic noisy building map (fgnlos.nlos.lidar_map) on the simulated canyon 2:
# the simulated city's own footprints, each moved 1-2 m, heights N(0, 3 m), 10% of the buildings
# missing (map.sim_noise: realistic, from the drive's seed). The map is Algorithm 2's height list,
# the LiDAR facades are aligned with its footprint edges, and its facades the LiDAR did not see are
# added. The plain LiDAR-only run of this drive: configs/sim_canyon2.yaml.
# Simulated drive modelled on the paper's urban canyon 2 (street 18 m wide, buildings 50-180 m, podiums + towers).
# Every sim.* key can be overridden with --set (sim.seed, sim.duration_s, sim.city.street_width_m, ...).
dataset: sim-canyon2-map
kind: sim
sim:
  preset: canyon2
  seed: 1
gnss:
  systems: [G, C]
  elev_mask_deg: 20.0      # the paper's ele_thres (Table 1)
  weights:
    model: eq12            # paper eq. 12 with Table 1's a, A, F, T
nlos:
  mode: skyplot            # Algorithm 3 on the skyplot ('exact': ray against the 3D facade)
lidar:
  source: scan             # 'truth' replaces perception by the city's exact facades
  # facades remembered over the last 20 s (fgnlos.nlos.facade_map), posed by the odometer; a wall
  # seen now takes the extent the map has seen of it. 20 s: tuned on seeds 11-13, not on the seeds
  # the tests and the demo run (a 30 s map moved recall by at most +0.01)
  map_s: 20
  # heights of Algorithm 2 looked up at the previous epoch's smoothed (fgo_window_huber) fix
  # moved by dead reckoning, not at the 15-20 m-off WLS fix (a post-processing prior)
  prior: window
map:
  buildings: sim           # the simulated city (or a KML / GeoJSON / CSV path)
  sim_noise: realistic     # 'exact' for the city as it is
methods: [wls, wls_ne, wls_nc, wls_nc_reflector, fgo_window, fgo_window_huber, fgo_window_nc_huber, fgo_window_nc_reflector_huber]

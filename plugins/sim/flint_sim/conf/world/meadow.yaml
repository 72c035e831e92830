# Open meadow: bright grass, wide tall-grass fields, few trees, clear sky.
# Only what differs from flint_sim.config.WorldConfig's defaults is listed; every field
# can be overridden (world.<field>=...).
name: meadow
ground: {short_grass: 0.5, tall_grass: 0.45, gravel: 0.05, sparse_grass: 0.4}
ground_feature_m: 14.0
puddles: 24
mud_patches: 18
tall_grass_patches: 24
rubble_patches: 12
trees: 45
bushes: 90
rocks: 20
logs: 6
conifer_fraction: 0.1
palette:
  dirt_trail:
    rgb: [150, 118, 80]
    lookalikes: [mud, dirt_road, leaf_litter]
    lookalike_prob: 0.25
    detail: [gravel, noise, brick]
  dirt_road:
    rgb: [196, 172, 132]
    look_hsv_jitter: [6.0, 0.15, 0.15]
    lookalikes: [dirt_trail, gravel]
    lookalike_prob: 0.25
    detail: [gravel, noise]
  short_grass:
    rgb: [104, 156, 58]
    jitter: 0.16
    look_hsv_jitter: [8.0, 0.18, 0.18]
    lookalikes: [tall_grass, sparse_grass]
    detail: [grass, noise]
  gravel:
    rgb: [160, 156, 144]
    look_hsv_jitter: [6.0, 0.2, 0.3]
    lookalikes: [rubble, dirt_road]
    detail: [gravel, brick]
  mud:
    rgb: [88, 66, 42]
    look_hsv_jitter: [6.0, 0.18, 0.2]
    lookalikes: [dirt_trail, leaf_litter]
    lookalike_prob: 0.4
    detail: [brick, gravel, noise]
    reflect: 0.15
    sheen: 0.35
  water:
    rgb: [84, 118, 142]
    look_hsv_jitter: [6.0, 0.15, 0.15]
    lookalikes: [mud]
    detail: [noise]
    reflect: 0.85
    sheen: 0.5
  tall_grass:
    rgb: [170, 168, 78]
    grain: 0.25
    streaks: 0.45
    look_hsv_jitter: [8.0, 0.18, 0.18]
    lookalikes: [short_grass, sparse_grass]
    detail: [grass]
  leaf_litter:
    rgb: [96, 72, 46]
    look_hsv_jitter: [8.0, 0.18, 0.2]
    lookalikes: [mud, dirt_trail]
    detail: [gravel, grass, noise]
  sparse_grass:
    rgb: [134, 160, 70]
    look_hsv_jitter: [8.0, 0.18, 0.18]
    lookalikes: [short_grass, tall_grass]
    detail: [grass, noise]
  rubble:
    rgb: [150, 146, 134]
    look_hsv_jitter: [6.0, 0.2, 0.3]
    lookalikes: [gravel]
    lookalike_prob: 0.4
    detail: [gravel, brick]
objects:
  leaves: [70, 118, 46]
  bush: [80, 124, 52]
trail: {half_width_m: 1.4, road_fraction: 0.2}
sky_zenith: [60, 120, 215]
sky_horizon: [200, 220, 240]
haze: 0.25
sun_elevation_deg: [40.0, 75.0]
light_colour: [1.0, 0.98, 0.9]

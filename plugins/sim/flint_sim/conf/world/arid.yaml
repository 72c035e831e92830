# Arid gravel: pale gravel plains, dry straw grass, many rocks, hazy warm sky.
# Only what differs from flint_sim.config.WorldConfig's defaults is listed; every field
# can be overridden (world.<field>=...).
name: arid
relief_m: 1.0
ground: {short_grass: 0.25, tall_grass: 0.2, gravel: 0.55, sparse_grass: 0.2}
ground_feature_m: 8.0
puddles: 9
mud_patches: 12
rubble_patches: 24
tall_grass_patches: 15
trees: 18
bushes: 110
rocks: 160
logs: 8
conifer_fraction: 0.3
palette:
  dirt_trail:
    rgb: [176, 124, 82]
    grain: 0.15
    lookalikes: [mud, dirt_road, leaf_litter]
    lookalike_prob: 0.25
    detail: [gravel, noise, brick]
  dirt_road:
    rgb: [214, 182, 140]
    look_hsv_jitter: [6.0, 0.15, 0.15]
    lookalikes: [dirt_trail, gravel]
    lookalike_prob: 0.25
    detail: [gravel, noise]
  short_grass:
    rgb: [150, 140, 82]
    hue_shift: [20, 10, -10]
    look_hsv_jitter: [8.0, 0.18, 0.18]
    lookalikes: [tall_grass, sparse_grass]
    detail: [grass, noise]
  gravel:
    rgb: [182, 164, 138]
    grain: 0.22
    look_hsv_jitter: [6.0, 0.2, 0.3]
    lookalikes: [rubble, dirt_road]
    detail: [gravel, brick]
  mud:
    rgb: [110, 80, 54]
    look_hsv_jitter: [6.0, 0.18, 0.2]
    lookalikes: [dirt_trail, leaf_litter]
    lookalike_prob: 0.4
    detail: [brick, gravel, noise]
    reflect: 0.15
    sheen: 0.35
  water:
    rgb: [96, 110, 112]
    look_hsv_jitter: [6.0, 0.15, 0.15]
    lookalikes: [mud]
    detail: [noise]
    reflect: 0.85
    sheen: 0.5
  tall_grass:
    rgb: [196, 174, 108]
    streaks: 0.4
    look_hsv_jitter: [8.0, 0.18, 0.18]
    lookalikes: [short_grass, sparse_grass]
    detail: [grass]
  leaf_litter:
    rgb: [134, 104, 72]
    look_hsv_jitter: [8.0, 0.18, 0.2]
    lookalikes: [mud, dirt_trail]
    detail: [gravel, grass, noise]
  sparse_grass:
    rgb: [172, 160, 98]
    look_hsv_jitter: [8.0, 0.18, 0.18]
    lookalikes: [short_grass, tall_grass]
    detail: [grass, noise]
  rubble:
    rgb: [170, 150, 126]
    look_hsv_jitter: [6.0, 0.2, 0.3]
    lookalikes: [gravel]
    lookalike_prob: 0.4
    detail: [gravel, brick]
objects:
  trunk: [110, 90, 70]
  leaves: [96, 112, 60]
  conifer: [70, 90, 56]
  bush: [112, 116, 70]
  rock: [168, 140, 116]
  log: [140, 118, 92]
trail: {road_fraction: 0.4, verge_material: gravel}
sky_zenith: [110, 150, 200]
sky_horizon: [226, 216, 196]
haze: 0.45
sun_elevation_deg: [55.0, 80.0]
light_colour: [1.0, 0.95, 0.85]

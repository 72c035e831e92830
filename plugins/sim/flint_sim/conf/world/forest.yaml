# Forest trail: shaded greens, dark dirt trail, an open wood of broadleaf and conifer trees, logs.
# Only what differs from flint_sim.config.WorldConfig's defaults is listed; every field
# can be overridden (world.<field>=...).
name: forest
ground: {short_grass: 0.45, tall_grass: 0.3, gravel: 0.1, leaf_litter: 0.35, sparse_grass: 0.15}
puddles: 33
mud_patches: 39
tall_grass_patches: 27
rubble_patches: 12
# no hazards across the trail here: with them the forest's layout baselines got worse, not better
# (the patches laid across are no longer at the edges; plugins/sim/README.md has the figures);
# meadow and arid keep the default share
lane_hazards: 0.0
# an open wood: with 230 trees and 140 bushes the trunks and crowns filled the image's top rows in
# every frame, and a fixed prior map that never looks at the image ranked the forest at AUROC
# 0.840 (issue 10 asks <= 0.80); 90 and 60 give 0.798 (plugins/sim/README.md has the figures)
trees: 90
bushes: 60
logs: 30
conifer_fraction: 0.55
palette:
  dirt_trail:
    rgb: [112, 84, 58]
    lookalikes: [mud, dirt_road, leaf_litter]
    lookalike_prob: 0.25
    detail: [gravel, noise, brick]
  dirt_road:
    rgb: [150, 124, 94]
    look_hsv_jitter: [6.0, 0.15, 0.15]
    lookalikes: [dirt_trail, gravel]
    lookalike_prob: 0.25
    detail: [gravel, noise]
  short_grass:
    rgb: [62, 104, 44]
    look_hsv_jitter: [8.0, 0.18, 0.18]
    lookalikes: [tall_grass, sparse_grass]
    detail: [grass, noise]
  gravel:
    rgb: [118, 114, 104]
    look_hsv_jitter: [6.0, 0.2, 0.3]
    lookalikes: [rubble, dirt_road]
    detail: [gravel, brick]
  mud:
    rgb: [64, 48, 34]
    look_hsv_jitter: [6.0, 0.18, 0.2]
    lookalikes: [dirt_trail, leaf_litter]
    lookalike_prob: 0.4
    detail: [brick, gravel, noise]
    reflect: 0.15
    sheen: 0.35
  water:
    rgb: [52, 70, 78]
    look_hsv_jitter: [6.0, 0.15, 0.15]
    lookalikes: [mud]
    detail: [noise]
    reflect: 0.85
    sheen: 0.5
  tall_grass:
    rgb: [96, 120, 52]
    look_hsv_jitter: [8.0, 0.18, 0.18]
    lookalikes: [short_grass, sparse_grass]
    detail: [grass]
  leaf_litter:
    look_hsv_jitter: [8.0, 0.18, 0.2]
    lookalikes: [mud, dirt_trail]
    detail: [gravel, grass, noise]
  sparse_grass:
    rgb: [88, 116, 50]
    look_hsv_jitter: [8.0, 0.18, 0.18]
    lookalikes: [short_grass, tall_grass]
    detail: [grass, noise]
  rubble:
    rgb: [112, 108, 100]
    look_hsv_jitter: [6.0, 0.2, 0.3]
    lookalikes: [gravel]
    lookalike_prob: 0.4
    detail: [gravel, brick]
objects:
  trunk: [80, 60, 44]
  leaves: [40, 86, 36]
  conifer: [28, 62, 38]
  bush: [46, 88, 38]
sky_zenith: [88, 128, 190]
sky_horizon: [176, 196, 214]
haze: 0.3
sun_elevation_deg: [35.0, 65.0]
light_colour: [0.95, 0.97, 0.92]

# Forest trail: shaded greens, dark dirt trail, dense broadleaf and conifer trees, logs.
# Every field of flint_sim.config.WorldConfig is listed so any can be overridden.
name: forest
size_m: 110.0
terrain_cells: 128
texture_px: 2048
relief_m: 0.8
relief_wavelength_m: 40.0
ground:
  short_grass: 0.45
  tall_grass: 0.3
  gravel: 0.1
  leaf_litter: 0.35
  sparse_grass: 0.15
ground_feature_m: 10.0
puddles: 10
mud_patches: 10
patch_radius_m:
- 0.8
- 2.5
trees: 230
bushes: 140
rocks: 40
logs: 30
conifer_fraction: 0.55
obstacle_band_m: 28.0
palette:
  dirt_trail:
    rgb:
    - 112
    - 84
    - 58
    jitter: 0.1
    grain: 0.12
    hue_shift:
    - 20
    - 15
    - -10
    streaks: 0.0
    world_hsv_jitter:
    - 10.0
    - 0.2
    - 0.15
    looks: 3
    look_hsv_jitter:
    - 6.0
    - 0.18
    - 0.18
    lookalikes:
    - mud
    - dirt_road
    - leaf_litter
    lookalike_prob: 0.25
    detail:
    - gravel
    - noise
    - brick
    detail_strength: 0.22
    detail_scale:
    - 0.5
    - 1.2
    look_patch_m: 8.0
    reflect: 0.0
    sheen: 0.0
  dirt_road:
    rgb:
    - 150
    - 124
    - 94
    jitter: 0.07
    grain: 0.06
    hue_shift:
    - 20
    - 15
    - -10
    streaks: 0.0
    world_hsv_jitter:
    - 10.0
    - 0.2
    - 0.15
    looks: 3
    look_hsv_jitter:
    - 6.0
    - 0.15
    - 0.15
    lookalikes:
    - dirt_trail
    - gravel
    lookalike_prob: 0.25
    detail:
    - gravel
    - noise
    detail_strength: 0.22
    detail_scale:
    - 0.5
    - 1.2
    look_patch_m: 8.0
    reflect: 0.0
    sheen: 0.0
  short_grass:
    rgb:
    - 62
    - 104
    - 44
    jitter: 0.14
    grain: 0.14
    hue_shift:
    - 30
    - 20
    - -5
    streaks: 0.1
    world_hsv_jitter:
    - 10.0
    - 0.2
    - 0.15
    looks: 3
    look_hsv_jitter:
    - 8.0
    - 0.18
    - 0.18
    lookalikes:
    - tall_grass
    - sparse_grass
    lookalike_prob: 0.3
    detail:
    - grass
    - noise
    detail_strength: 0.22
    detail_scale:
    - 0.5
    - 1.2
    look_patch_m: 8.0
    reflect: 0.0
    sheen: 0.0
  gravel:
    rgb:
    - 118
    - 114
    - 104
    jitter: 0.08
    grain: 0.3
    hue_shift:
    - 10
    - 5
    - 0
    streaks: 0.0
    world_hsv_jitter:
    - 10.0
    - 0.2
    - 0.15
    looks: 3
    look_hsv_jitter:
    - 6.0
    - 0.2
    - 0.3
    lookalikes:
    - rubble
    - dirt_road
    lookalike_prob: 0.3
    detail:
    - gravel
    - brick
    detail_strength: 0.22
    detail_scale:
    - 0.5
    - 1.2
    look_patch_m: 8.0
    reflect: 0.0
    sheen: 0.0
  mud:
    rgb:
    - 64
    - 48
    - 34
    jitter: 0.1
    grain: 0.05
    hue_shift:
    - -10
    - -8
    - -5
    streaks: 0.0
    world_hsv_jitter:
    - 10.0
    - 0.2
    - 0.15
    looks: 3
    look_hsv_jitter:
    - 6.0
    - 0.18
    - 0.2
    lookalikes:
    - dirt_trail
    - leaf_litter
    lookalike_prob: 0.4
    detail:
    - brick
    - gravel
    - noise
    detail_strength: 0.22
    detail_scale:
    - 0.5
    - 1.2
    look_patch_m: 8.0
    reflect: 0.15
    sheen: 0.35
  water:
    rgb:
    - 52
    - 70
    - 78
    jitter: 0.06
    grain: 0.03
    hue_shift:
    - 10
    - 20
    - 30
    streaks: 0.0
    world_hsv_jitter:
    - 10.0
    - 0.2
    - 0.15
    looks: 3
    look_hsv_jitter:
    - 6.0
    - 0.15
    - 0.15
    lookalikes:
    - mud
    lookalike_prob: 0.3
    detail:
    - noise
    detail_strength: 0.22
    detail_scale:
    - 0.5
    - 1.2
    look_patch_m: 8.0
    reflect: 0.85
    sheen: 0.5
  tall_grass:
    rgb:
    - 96
    - 120
    - 52
    jitter: 0.16
    grain: 0.22
    hue_shift:
    - 30
    - 20
    - -15
    streaks: 0.35
    world_hsv_jitter:
    - 10.0
    - 0.2
    - 0.15
    looks: 3
    look_hsv_jitter:
    - 8.0
    - 0.18
    - 0.18
    lookalikes:
    - short_grass
    - sparse_grass
    lookalike_prob: 0.3
    detail:
    - grass
    detail_strength: 0.22
    detail_scale:
    - 0.5
    - 1.2
    look_patch_m: 8.0
    reflect: 0.0
    sheen: 0.0
  leaf_litter:
    rgb:
    - 70
    - 50
    - 32
    jitter: 0.14
    grain: 0.28
    hue_shift:
    - 24
    - 10
    - -6
    streaks: 0.05
    world_hsv_jitter:
    - 10.0
    - 0.2
    - 0.15
    looks: 3
    look_hsv_jitter:
    - 8.0
    - 0.18
    - 0.2
    lookalikes:
    - mud
    - dirt_trail
    lookalike_prob: 0.3
    detail:
    - gravel
    - grass
    - noise
    detail_strength: 0.22
    detail_scale:
    - 0.5
    - 1.2
    look_patch_m: 8.0
    reflect: 0.0
    sheen: 0.0
  sparse_grass:
    rgb:
    - 88
    - 116
    - 50
    jitter: 0.14
    grain: 0.2
    hue_shift:
    - 26
    - 18
    - -10
    streaks: 0.25
    world_hsv_jitter:
    - 10.0
    - 0.2
    - 0.15
    looks: 3
    look_hsv_jitter:
    - 8.0
    - 0.18
    - 0.18
    lookalikes:
    - short_grass
    - tall_grass
    lookalike_prob: 0.3
    detail:
    - grass
    - noise
    detail_strength: 0.22
    detail_scale:
    - 0.5
    - 1.2
    look_patch_m: 8.0
    reflect: 0.0
    sheen: 0.0
  rubble:
    rgb:
    - 112
    - 108
    - 100
    jitter: 0.08
    grain: 0.36
    hue_shift:
    - 10
    - 6
    - 0
    streaks: 0.0
    world_hsv_jitter:
    - 10.0
    - 0.2
    - 0.15
    looks: 3
    look_hsv_jitter:
    - 6.0
    - 0.2
    - 0.3
    lookalikes:
    - gravel
    lookalike_prob: 0.4
    detail:
    - gravel
    - brick
    detail_strength: 0.22
    detail_scale:
    - 0.5
    - 1.2
    look_patch_m: 8.0
    reflect: 0.0
    sheen: 0.0
objects:
  trunk:
  - 80
  - 60
  - 44
  leaves:
  - 40
  - 86
  - 36
  conifer:
  - 28
  - 62
  - 38
  bush:
  - 46
  - 88
  - 38
  rock:
  - 128
  - 124
  - 118
  log:
  - 104
  - 80
  - 58
  jitter: 0.15
  world_hsv_jitter:
  - 8.0
  - 0.15
  - 0.15
trail:
  radius_m: 32.0
  wobble: 0.2
  half_width_m: 1.3
  road_half_width_m: 2.0
  road_fraction: 0.3
  material: dirt_trail
  verge_m: 1.0
  verge_material: short_grass
  edge_noise_m: 0.15
sky_zenith:
- 88
- 128
- 190
sky_horizon:
- 176
- 196
- 214
haze: 0.3
sun_elevation_deg:
- 35.0
- 65.0
light_colour:
- 0.95
- 0.97
- 0.92

# Open meadow: bright grass, wide tall-grass fields, few trees, clear sky.
# Every field of flint_sim.config.WorldConfig is listed so any can be overridden.
name: meadow
size_m: 110.0
terrain_cells: 128
texture_px: 2048
relief_m: 0.8
relief_wavelength_m: 40.0
ground:
  short_grass: 0.5
  tall_grass: 0.45
  gravel: 0.05
  sparse_grass: 0.4
ground_feature_m: 14.0
puddles: 12
mud_patches: 8
patch_radius_m:
- 0.8
- 2.5
trees: 45
bushes: 90
rocks: 20
logs: 6
conifer_fraction: 0.1
obstacle_band_m: 28.0
palette:
  dirt_trail:
    rgb:
    - 150
    - 118
    - 80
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
    - 196
    - 172
    - 132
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
    - 104
    - 156
    - 58
    jitter: 0.16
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
    - 160
    - 156
    - 144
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
    - 88
    - 66
    - 42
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
    - 84
    - 118
    - 142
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
    - 170
    - 168
    - 78
    jitter: 0.16
    grain: 0.25
    hue_shift:
    - 30
    - 20
    - -15
    streaks: 0.45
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
    - 96
    - 72
    - 46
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
    - 134
    - 160
    - 70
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
    - 150
    - 146
    - 134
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
  - 92
  - 70
  - 50
  leaves:
  - 70
  - 118
  - 46
  conifer:
  - 34
  - 70
  - 42
  bush:
  - 80
  - 124
  - 52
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
  half_width_m: 1.4
  road_half_width_m: 2.0
  road_fraction: 0.2
  material: dirt_trail
  verge_m: 1.0
  verge_material: short_grass
  edge_noise_m: 0.15
sky_zenith:
- 60
- 120
- 215
sky_horizon:
- 200
- 220
- 240
haze: 0.25
sun_elevation_deg:
- 40.0
- 75.0
light_colour:
- 1.0
- 0.98
- 0.9

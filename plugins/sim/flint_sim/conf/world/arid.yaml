# Arid gravel: pale gravel plains, dry straw grass, many rocks, hazy warm sky.
# Every field of flint_sim.config.WorldConfig is listed so any can be overridden.
name: arid
size_m: 110.0
terrain_cells: 128
texture_px: 2048
relief_m: 1.0
relief_wavelength_m: 40.0
ground:
  short_grass: 0.25
  tall_grass: 0.2
  gravel: 0.55
  sparse_grass: 0.2
ground_feature_m: 8.0
puddles: 4
mud_patches: 5
patch_radius_m:
- 0.8
- 2.5
trees: 18
bushes: 110
rocks: 160
logs: 8
conifer_fraction: 0.3
obstacle_band_m: 28.0
palette:
  dirt_trail:
    rgb:
    - 176
    - 124
    - 82
    jitter: 0.1
    grain: 0.15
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
    - 214
    - 182
    - 140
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
    - 150
    - 140
    - 82
    jitter: 0.14
    grain: 0.14
    hue_shift:
    - 20
    - 10
    - -10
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
    - 182
    - 164
    - 138
    jitter: 0.08
    grain: 0.22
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
    - 110
    - 80
    - 54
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
    - 96
    - 110
    - 112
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
    - 196
    - 174
    - 108
    jitter: 0.16
    grain: 0.22
    hue_shift:
    - 30
    - 20
    - -15
    streaks: 0.4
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
    - 134
    - 104
    - 72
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
    - 172
    - 160
    - 98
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
    - 170
    - 150
    - 126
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
  - 110
  - 90
  - 70
  leaves:
  - 96
  - 112
  - 60
  conifer:
  - 70
  - 90
  - 56
  bush:
  - 112
  - 116
  - 70
  rock:
  - 168
  - 140
  - 116
  log:
  - 140
  - 118
  - 92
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
  road_fraction: 0.4
  material: dirt_trail
  verge_m: 1.0
  verge_material: gravel
  edge_noise_m: 0.15
sky_zenith:
- 110
- 150
- 200
sky_horizon:
- 226
- 216
- 196
haze: 0.45
sun_elevation_deg:
- 55.0
- 80.0
light_colour:
- 1.0
- 0.95
- 0.85

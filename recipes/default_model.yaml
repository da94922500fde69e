# The shipped digit model (service/recognition/default_model/): Bi-LSTM, 64 hidden per direction, on the
# wrench and the touch path recovered from it, Adam from 0.002 decaying to 0 along a cosine over 200
# epochs, the paper's 70/30 split, physical augmentation (half the cases reversed and every case turned
# by a fresh multiple of 45° plus up to ±10° each epoch: people write upright or turned as they stand at
# a side or a corner of the pad; every stroke bent a little and its friction scaled), a random crop of
# up to 15 % of half the cases' starts and half their ends each epoch; a "no digit" class trained on
# parts and joins of the training digits, taps and garbage (half as many as the digits); read at 4
# rotations 90° apart, probabilities averaged.
# How these settings were chosen: service/recognition/default_model/REPORT.md and tools/make_default_model.py.
#
#   digitact train --recipe recipes/default_model.yaml -o out/rebuilt           # train (datasets cached)
#   digitact train --recipe recipes/default_model.yaml --check                  # rebuild, compare the weights
#
# Every dataset is simulated as a real robot streams it (link-side torques with noise, offsets, drift and
# the gear's ripple; v exact, noisy or absent in turn; 100–1000 Hz; each session's robot a little off the
# model): the DatasetSpec defaults, which tests/test_recipes.py checks against the shipped model.json.
classifier:
  architecture: bilstm
  channels: wrench+touch
  hidden: 64
  no_digit_class: true
training:
  epochs: 200
  learning_rate: 0.002
  lr_schedule: cosine
  batch_size: 64
  seed: 0
  test_fraction: 0.3
  augment: physical
  reversed_copies: true
  random_rotation: true
  rotation_range_deg: 180.0
  # On a grid: a 1 and a 7 are nearly the same stroke turned by 20–30°, which a network blind to every
  # angle cannot tell apart (most of the errors of the model trained on uniform angles).
  rotation_step_deg: 45.0
  rotation_jitter_deg: 10.0
  # Writers and fingers we did not model: each case's stroke bent by a smooth random displacement field
  # (waves of up to 0.25 times the digit's RMS radius) and its friction scaled by e^±0.8 (a finger of
  # friction 0.2 to 1 where the writer model's has 0.45) each epoch. With them the validation rule reads
  # 97.55 % (without: 97.50 %) and fresh writers drawn at friction 0.2-1 read 93.3-98.8 % instead of
  # 91.2-98.8 % (python tools/finger_friction.py).
  elastic_warp: 0.25
  friction_log_scale: 0.8
  crop_fraction: 0.15
  reject_threshold: 0.6
  no_digit_share: 0.5
  # The class's threshold: the largest at which every kind of no-digit touch made from the validation
  # writers' digits is still rejected at >= 95 % (python tools/no_digit_threshold.py).
  no_digit_threshold: 0.8
  # Multiples of 90°, on the training's grid (by the validation rule K = 1, 2, 4, 8 read 97.08, 97.60,
  # 97.50, 97.66 %; 4 loses less than 2 to a writer 10° off the pad's axes: 97.08 against 96.72 %).
  inference_rotations: 4
threads: 2
# The cache tools/make_default_model.py has always used: its validation and scored sets sit beside these.
cache_dir: out/default_model_work
datasets:
  # 60 writers × 5 of each digit at 6 random poses, quasi-static contact.
  - name: train, fast physics
    spec: {users: 60, per_digit: 5, poses: "random:6", physics: fast, seed: 1000, first_user: 1}
  # 40 other writers × 3 at 3 poses in the full Drake world with real contact.
  - name: train, full physics
    spec: {users: 40, per_digit: 3, poses: "random:3", physics: full, seed: 5000, first_user: 401}
  # 40 more × 2 drawn reversed, full contact.
  - name: train, full physics, reversed
    variants: [reversed]
    spec: {users: 40, per_digit: 2, poses: "random:3", physics: full, seed: 5100, first_user: 441}

# The paper's Table 2 setting (and `digitact train`'s defaults): Bi-LSTM with 23 hidden units per
# direction on the pad wrench (Fx..Mz), Adam at a constant 0.002, 500 epochs, batches of 64, the 70/30
# split, no augmentation, read as drawn.
#
#   digitact train DATASET --recipe recipes/paper.yaml -o MODEL_DIR
#
# No datasets here: the paper's are the published .mat files (`digitact import-mat`) or a simulated set
# (`digitact simulate`), given on the command line.
classifier:
  architecture: bilstm
  channels: wrench
  hidden: 23
training:
  epochs: 500
  learning_rate: 0.002
  lr_schedule: constant
  batch_size: 64
  seed: 0
  test_fraction: 0.3
  augment: none
  inference_rotations: 1
threads: 2

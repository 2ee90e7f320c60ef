# Praxis cognitive assessment gestures (14 dynamic gestures, 1,247 videos).
# The paper (§8-§9) keeps the optimizer, learning rate and decay of ChaLearn and says the
# numbers of neurons of the FC layers and of the LSTM hidden/cell states are "(reduced)
# adapted to avoid over-fitting", WITHOUT giving the numbers. The widths below are our
# choice (a quarter of ChaLearn's, same depth), not the paper's.
# No 47-class pre-training (Praxis has 14 classes, and the reduced widths cannot reuse the
# ChaLearn weights): the head trains from scratch, so only phase `all` has epochs. To start
# from a trained head of the same widths use --set training.init_from=RUN/head.keras and
# give the earlier phases epochs.
name: praxis
prepare:
  crop_size: 224            # S: as for ChaLearn (the released code's 224 x 224)
  sequence_length: 40       # T (paper §6.2)
  layout: paper
  backend: mediapipe        # ours: MediaPipe Holistic when a video has no OpenPose JSON
  min_frames: 5             # ours
  workers: 4                # ours
  crop_encoding: lzf          # ours: uint8 arrays (jpeg / png: one image per crop, see chalearn.yaml)
  jpeg_quality: 90          # ours: PSNR 46.5 dB on real IsoGD crops at 224 px (benchmarks/project_isogd.py); jpeg only
static_detector:
  input_size: null          # null = prepare.crop_size
  weights: imagenet         # the paper fine-tunes an ImageNet Inception V3 (§4)
  epochs: 10                # ours
  batch_size: 32            # ours
  learning_rate: 1.0e-4     # ours
  run_eagerly: false
  embed_batch_size: 64      # ours
  frame_stride: 1           # train on every k-th frame's crops (1: all)
  bn_recalibration_batches: 50   # batches re-estimating the BatchNorm statistics after training
  batch_norm_momentum: null # BatchNorm momentum while training (null: Inception V3's 0.99)
  graph_optimizer: true     # TensorFlow's grappler on the train step (its layout passes matter on a GPU)
depth:
  weights: null             # null = the shipped weights/depth
data:
  embeddings: null
  features: null
  static_detector: null
  train_split: train
  valid_split: valid
  validation_fraction: 0.2
  shuffle_buffer: 1024
model:
  sequence_length: null     # null = T of the embeddings file (prepare.sequence_length, stated once)
  embedding_dim: 1024
  pose_dim: 129
  pose_units: 64
  fusion_units: 256
  rnn_units: [256, 256, 256]
  cell: lstm
  dynamic_units: 128
  fusion_dropout: 0.85
  dropout: 0.5
  use_mask: false
training:
  seed: 7
  batch_size: 32
  learning_rate: 1.0e-3
  decay: 1.0e-3
  steps_per_epoch: null
  validation_steps: null
  pretrain:
    enabled: false
    top_k: 47
    learning_rate: 1.0e-5
    decay: 0.0
    epochs: 0
  phases:
    head: 0
    last_rnn: 0
    all_rnn: 0
    all: 300
  train_cnn: false
  init_from: null
  strategy: default
  peer_timeout: 300          # multi_worker: seconds to wait for a lost worker before a one-line error
  checkpoint:
    save_last: true
    save_best: true
    monitor: val_accuracy
    mode: max
    export: best             # RUN/head.keras = the best validation checkpoint (last: final epoch)
  jit_compile: null          # XLA for the train step; null = Keras "auto"
  run_eagerly: false         # debugging only
  verbose: auto             # Keras progress: a bar per batch in a terminal, one line per epoch in a log

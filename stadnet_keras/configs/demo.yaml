# Demo / smoke test on the synthetic set: tiny widths, a few epochs per stage, runs on a
# laptop CPU in about a minute. Never a reproduction of the paper.
# sequence_length, embedding_dim and pose_dim are null: taken from the embeddings file.
name: demo
prepare:
  crop_size: 75             # ours: Inception V3's smallest input keeps the CPU demo short (paper: 224)
  sequence_length: 40       # T (paper §6.2)
  layout: paper
  backend: mediapipe        # unused by the demo: the synthetic set ships its OpenPose JSON
  min_frames: 5
  workers: 1
  crop_encoding: lzf          # ours: uint8 arrays, as the README's ablation (jpeg gave the same 75.0 % fused top-1, seed 7: results.md)
  jpeg_quality: 90          # ours: PSNR 46.5 dB on real IsoGD crops at 224 px (benchmarks/project_isogd.py); jpeg only
static_detector:
  input_size: null          # null = prepare.crop_size
  weights: none             # ours: from scratch on the synthetic crops (no download)
  epochs: 1                 # ours: one pass at lr 1e-3 over every 2nd frame (69 steps, 81 % on held-out crops)
  batch_size: 32            #   keeps the CPU demo short; 4 epochs at 1e-4 over every frame (552 steps, 85 %) took
  learning_rate: 1.0e-3     #   430 s of a 607 s demo for the same end result
  run_eagerly: false
  embed_batch_size: 64
  frame_stride: 2           # ours: neighbouring frames at 10 fps are near copies (validation too; 3 lost 14 points)
  bn_recalibration_batches: 0    # ours: not needed with the momentum below (the 20-batch pass cost 13 s)
  batch_norm_momentum: 0.9  # ours: moving statistics that follow 68 steps from scratch (0.99 needs the pass)
  graph_optimizer: false    # ours: grappler took 3 s of the 10 s first step and no step got faster (CPU)
  # tried and left out: cutting the idle hand's "none" crops (half of all) to the other classes' count saved
  # 17 of the 68 steps but left the hand stream near chance (fused 34.7 %, hands 27.8 %, 3 seeds)
depth:
  weights: null             # null = the shipped weights/depth
data:
  embeddings: null
  features: null
  static_detector: null
  train_split: train
  valid_split: valid
  validation_fraction: 0.2
  shuffle_buffer: 256
model:
  sequence_length: null
  embedding_dim: null
  pose_dim: null
  pose_units: 16
  fusion_units: 32
  rnn_units: [32, 32]
  cell: lstm
  dynamic_units: 16
  fusion_dropout: 0.5
  dropout: 0.2
  use_mask: false
training:
  seed: 7
  batch_size: 8
  learning_rate: 3.0e-3     # faster than the paper's 1e-3: the demo has a few dozen clips
  decay: 1.0e-3
  steps_per_epoch: null
  validation_steps: null
  pretrain:
    enabled: true
    top_k: 3
    learning_rate: 3.0e-3   # faster than the paper's 1e-5 so the demo learns something
    decay: 0.0
    epochs: 15
  phases:
    head: 8
    last_rnn: 8
    all_rnn: 8
    all: 25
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

# ChaLearn LAP IsoGD 2016, 249 classes: the paper's hyper-parameters (Mazhar et al. 2021, §7-§9).
# Pre-training on the 47 most frequent classes (lr 1e-5, validation split 0.2), then
# transfer to all classes (new dynamic_fc + dynamic_gesture) and four phases with
# Adam lr 1e-3, old-Keras decay 1e-3.
# Epoch budgets are ours: the paper reports "approximately 66,000" pre-training epochs and
# "approximately 2,700" transfer epochs in total, without the phase boundaries or the size
# of an epoch. Change them with --set training.phases.head=N etc.
name: chalearn
prepare:                    # `stadnet prepare` (also read by train-static, embed, predict, stream)
  crop_size: 224            # S: the released code's 224 x 224 hand crops (the paper does not state it)
  sequence_length: 40       # T, frames per clip (paper §6.2)
  layout: paper             # 97-d pose vector as in the paper's text (released: the authors' code)
  backend: mediapipe        # ours: MediaPipe Holistic when a video has no OpenPose JSON (the paper used OpenPose)
  min_frames: 5             # ours: shorter videos are listed as too_short
  workers: 4                # ours: preparation processes
  crop_encoding: jpeg         # ours: one JPEG per crop, 1/12 of lzf's bytes on real IsoGD (18 vs 217 GB); lzf = arrays, png = lossless
  jpeg_quality: 90          # ours: PSNR 46.5 dB on real IsoGD crops at 224 px (benchmarks/project_isogd.py); jpeg only
static_detector:            # `stadnet train-static` and `stadnet embed`
  input_size: null          # null = prepare.crop_size (the detector takes the crops prepare cuts)
  weights: imagenet         # the paper fine-tunes an ImageNet Inception V3 (§4)
  epochs: 10                # ours: OpenSign's fine-tuning schedule is not given
  batch_size: 32            # ours
  learning_rate: 1.0e-4     # ours
  run_eagerly: false        # debugging only
  embed_batch_size: 64      # ours: frames per detector call in `stadnet embed`
  frame_stride: 1           # train on every k-th frame's crops (1: all)
  bn_recalibration_batches: 50   # batches re-estimating the BatchNorm statistics after training
  batch_norm_momentum: null # BatchNorm momentum while training (null: Inception V3's 0.99)
  graph_optimizer: true     # TensorFlow's grappler on the train step (its layout passes matter on a GPU)
depth:
  weights: null             # null = the shipped weights/depth (trained on generated poses, weights/depth/README.md)
data:
  embeddings: null          # embeddings HDF5 from `stadnet embed` (or --embeddings)
  features: null
  static_detector: null
  train_split: train
  valid_split: valid
  validation_fraction: 0.2  # pre-training validation split (paper: 0.2)
  shuffle_buffer: 2048
model:
  sequence_length: null     # null = T of the embeddings file (prepare.sequence_length, stated once)
  embedding_dim: 1024       # static detector embedding per hand
  pose_dim: 129             # x_dyn
  pose_units: 256
  fusion_units: 1024
  rnn_units: [1024, 1024, 1024]   # 3 stacked LSTM blocks (the released code uses GRU: cell=gru)
  cell: lstm
  dynamic_units: 512
  fusion_dropout: 0.85
  dropout: 0.5
  use_mask: false
training:
  seed: 7
  batch_size: 32            # not given in the paper
  learning_rate: 1.0e-3
  decay: 1.0e-3             # old Keras `decay`: lr / (1 + decay * iterations), restarted each phase
  steps_per_epoch: null
  validation_steps: null
  pretrain:
    enabled: true
    top_k: 47
    learning_rate: 1.0e-5
    decay: 0.0              # the paper gives no decay for pre-training
    epochs: 200
  phases:
    head: 20
    last_rnn: 20
    all_rnn: 40
    all: 120
  train_cnn: false
  init_from: null
  strategy: default         # default | mirrored | multi_worker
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

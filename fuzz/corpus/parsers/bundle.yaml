format_version: 2
model_id: cnn-mc-dropout-fused-w400-s7
model:
  architecture: cnn
  uq_method: mc-dropout
  filters: [16, 32]
  kernels: [8, 5]
  pool: 4
  lstm_units: [32]
  dropout: 0.200000003
  mc_samples: 10
  ensemble_members: 5
  member_uq: none
  prior_sigma: 1
  temperature: 6.26098108
class_names: [rock, sand]
input_channels: [wx, wy, wz, ax, ay, az, wheel0_speed, wheel0_accel, wheel0_effort, wheel1_speed, wheel1_accel, wheel1_effort, wheel2_speed, wheel2_accel, wheel2_effort, wheel3_speed, wheel3_accel, wheel3_effort]
sample_rate_hz: 100
window_samples: 400
step_samples: 100
stride: 1
normalizer:
  mean: [-0.000658602861, 0.0323869549, 0.00230987463, -0.058911562, -0.0329208113, 3.80307484, 2.16891527, 0.0040086261, 1.80115592, 2.17121601, 0.0038963363, 1.80126667, 2.16928434, 0.0040431302, 1.80110848, 2.17128944, 0.00403264258, 1.80156231]
  stddev: [0.176922768, 0.201304048, 0.0672690794, 0.613808095, 0.454870045, 0.674095392, 0.357791156, 1.75526309, 0.390687674, 0.35603264, 1.7427336, 0.391257137, 0.357952118, 1.75080931, 0.391109139, 0.355826795, 1.75024796, 0.390993327]
metrics:
  best_epoch: 4
  split_block_seconds: 20
  split_by_recording: 0
  split_fold: 0
  split_folds: 0
  split_seed: 1
  temperature: 6.2609812589861251
  test_accuracy: 0.95894428152492672
  test_ece_top_label: 0.11600012513549446
  test_entropy_mean: 0.34189753738283851
  test_f1_weighted: 0.95947868447201956
  test_windows: 341
  train_windows_per_s: 2725.4954579236301

# The Vulpi et al. (2021) terrain dataset in shared/data/vulpi: a wheeled robot on four
# terrains, IMU at ~50 Hz and wheel odometry/current at ~15 Hz, one folder per class.
# `root` is relative to this file; `--root` on the command line overrides it.
root: ../../../shared/data/vulpi
layout: class-folders
rate_hz: 50
classes: [CONCRETE, DIRT_ROAD, PLOUGHED, UNPLOUGHED]
streams:
  - {name: imu, prefix: imu, time_column: time, time_unit: s,
     channels: [wx, wy, wz, ax, ay, az], resample: linear}
  - {name: wheels, prefix: pro, time_column: time, time_unit: s,
     channels: [velL, velR, curL, curR], resample: hold}
# Stationary stretches: both wheel speeds under 0.05 (rad/s) for at least 1 s.
idle: {speed_channels: [velL, velR], threshold: 0.05, min_seconds: 1}

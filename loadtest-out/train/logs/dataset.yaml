root: .
layout: labelled-csv
rate_hz: 100
classes: [rock, sand]
label_column: label
streams:
  - {name: imu, time_column: time_ns, time_unit: ns, channels: [wx, wy, wz, ax, ay, az], resample: linear}
  - {name: joints, time_column: time_ns, time_unit: ns, channels: [wheel0_speed, wheel0_accel, wheel0_effort, wheel1_speed, wheel1_accel, wheel1_effort, wheel2_speed, wheel2_accel, wheel2_effort, wheel3_speed, wheel3_accel, wheel3_effort], resample: linear}
  - {name: pose, time_column: time_ns, time_unit: ns, channels: [x_m, y_m, z_m, yaw_rad], resample: linear, role: pose}
idle: {speed_channels: [wheel0_speed, wheel1_speed, wheel2_speed, wheel3_speed], threshold: 0.29999999999999999, min_seconds: 1}

# The paper's full experiment (De Lucas Álvarez et al. 2023, PAPER.md): 216 BOHB studies,
#   3 input sets x 3 UQ methods x 6 architectures x 4 sequence settings
# on logs at 100 Hz with streams `imu` and `joints`, as the paper's AsguardIV (and Regolith's
# simulator) record them. Each study: BOHB, budgets 1..50 epochs, eta 3, 20 iterations.
#
# One machine (days):
#   build/clients/regolith tune --grid data/specs/paper-grid.yaml --data LOGS --min-budget 1 \
#       --max-budget 50 --eta 3 --iterations 20 --workers 2 --out paper-studies
# A cluster (README, "Studies on a cluster"): the same command under mpirun or srun, then
#   build/clients/regolith tune-report --studies paper-studies   # Table 2 and the figures
inputs: [imu, joints, fused]
uq: [mc-dropout, dropconnect, flipout]
architectures: [cnn, lstm, cnn-lstm, fcn, resnet, encoder]
sequences:
  - {window: 400, step: 100}                # sliding window, 4 s every 1 s
  - {window: 1000, step: 100}               # sliding window, 10 s every 1 s
  - {window: 50, step: 100, subsample: 8}   # subsampled, every 8th sample over 4 s
  - {window: 63, step: 100, subsample: 16}  # subsampled, every 16th sample over 10 s

# Per-epoch training costs behind the paper grid's wall-time estimate (README, "Studies on a
# cluster"): every architecture, UQ method and sequence setting of data/specs/paper-grid.yaml
# on the fused inputs (18 channels, the widest), a few random configurations of the paper's
# space at one epoch each. scripts/grid_estimate.py turns the runs into the estimate.
inputs: [fused]
uq: [mc-dropout, dropconnect, flipout]
architectures: [cnn, lstm, cnn-lstm, fcn, resnet, encoder]
sequences:
  - {window: 400, step: 100}
  - {window: 1000, step: 100}
  - {window: 50, step: 100, subsample: 8}
  - {window: 63, step: 100, subsample: 16}

# A study grid over the Vulpi data (regolith tune --grid): inputs x UQ x architecture x
# sequence setting, one resumable study each, then report.html / report.json over all
# candidates. The paper's full grid is 216 studies; this is a subset sized for a laptop.
#   build/clients/regolith tune --grid data/specs/vulpi-grid.yaml --data data/specs/vulpi.yaml \
#       --block-seconds 5 --min-budget 1 --max-budget 27 --eta 3 --iterations 4 --workers 2 \
#       --out vulpi-studies
inputs: [imu, fused]
uq: [mc-dropout, dropconnect, flipout]
architectures: [cnn, cnn-lstm]
sequences:
  - {window: 85, step: 5}               # 1.7 s every 0.1 s (sliding)
  - {window: 43, step: 5, subsample: 2} # the same span, every second sample

# The paper grid scaled down for tests and a first try (2 studies): the same keys, one input
# set, one UQ method, the CNN, both kinds of sequence setting. tests/cluster runs it over MPI.
#   build/clients/regolith tune --grid data/specs/paper-grid-small.yaml --data LOGS \
#       --min-budget 1 --max-budget 3 --eta 3 --iterations 2 --out small-studies
inputs: [imu]
uq: [mc-dropout]
architectures: [cnn]
sequences:
  - {window: 100, step: 25}
  - {window: 50, step: 25, subsample: 2}

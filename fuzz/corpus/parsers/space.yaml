parameters:
  - {name: dropout, type: float, low: 0.1, high: 0.4}
  - {name: learning_rate, type: log-float, low: 1e-4, high: 1e-1}
remove: [pool]

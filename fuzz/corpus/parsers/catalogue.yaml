classes:
  - {name: rock, cost: 0.3}
  - {name: sand, cost: 2.0}
  - {name: cliff, cost: 0, lethal: true}

# A user draws three digits, taps the arm and double taps it (digitact sim-robot --scenario ...).
robot_id: sim-robot
pose: home
seed: 3
steps:
  - wait: 1.5
  - draw: 4
  - wait: 1.5
  - draw: 2
  - wait: 1.5
  - draw: 7
    variant: reversed
  - wait: 1.5
  - tap: 4
  - wait: 1.5
  - double_tap: 3
  - wait: 1.0

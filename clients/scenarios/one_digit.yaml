# The shortest useful scenario: one digit (the container smoke test streams it).
robot_id: sim-robot
seed: 1
steps:
  - wait: 1.5
  - draw: 3

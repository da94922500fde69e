# The scripted user of the fruit-delivery demo (digitact demo runs it with the task client):
# draw 1 (the apple), confirm with a tap, interrupt the motion with a touch, resume with a double tap.
robot_id: sim-robot
pose: home
seed: 2
# The same hand in the protocol as taught (the demo shows the task, not a hard hand): in its own
# family (loopy) seed 2's 1 leans its stem down-right, where a 1 meets a 7 turned by some 30°, and was
# read 1 at 66-76 % by the model before; by this one 1 at 83 %, over LCM 7 at 55 % (REPORT.md: how often).
style: school
steps:
  - wait: 1.5
  - draw: 1          # Idle -> Digit detection (1); the robot says the digit and asks to confirm
  - wait: 1.0
  - tap: 4           # the confirming touch: Digit detection -> Motion (3)
  - wait_for: moving
    timeout_s: 30
  - wait: 1.2
  - tap: 3           # contact during the motion: Motion -> Stop (5)
  - wait_for: paused
    timeout_s: 30
  - wait: 1.5
  - double_tap: 4    # Stop -> Motion (6)
  - wait_for: moving
    timeout_s: 30
  - wait_for: idle   # fetched and brought back: Motion -> Idle (4)
    timeout_s: 60
    hold_s: 1.0

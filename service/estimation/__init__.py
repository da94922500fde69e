"""Joint-torque based estimation: momentum observer, pad wrench, touch point, contact isolation."""

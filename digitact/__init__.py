"""DigiTact: digits drawn on a cobot's touchpad, read through its own joint torque sensing."""

__version__ = "0.1.0"

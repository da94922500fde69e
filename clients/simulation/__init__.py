"""Drake simulations of the iiwa, its touchpad and what touches it."""

"""Task clients: logic that subscribes to DigiTact events and drives a robot (the fruit delivery demo)."""

"""Clients of the DigiTact service and the Drake simulation that stands in for a robot."""

"""Data package: DigiTact's Drake model files (``package://digitact_models/...``)."""

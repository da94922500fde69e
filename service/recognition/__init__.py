"""From pad wrench to digits: baseline correction, segmentation, resampling (and later the classifiers)."""

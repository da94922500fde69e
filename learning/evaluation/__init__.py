"""Evaluation of digit models: the paper's experiments, accuracy tables and figures, as a markdown report."""

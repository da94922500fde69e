"""Learning: what makes and judges digit models, apart from the service that runs them.

Datasets (``datasets``: simulated sessions cut by the online chain; ``mat_import``: the published .mat
files), training (``training``: the fit loop; ``recipes``: typed YAML recipes under ``recipes/``) and
evaluation (``evaluation``: the paper's experiments, reports, figures). The service never imports this
package (tests/test_architecture.py): a server needs the trained model, not the code that trained it.
"""

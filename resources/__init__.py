"""Data files of lbcore and lbviewer, read with ``importlib.resources.files("resources")``.

``presets.json``: the model's named parameter sets and the paper's moved and scaled
surfaces; ``reference.json``: the paper's published numbers and the golden values
tests compare against; ``icon.svg`` / ``icon.png``: the viewer's window icon;
``samples/``: sample surfaces in every format the readers take (made by
``python -m lbcore.io.samples``).
"""

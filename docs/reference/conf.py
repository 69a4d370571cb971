"""Sphinx configuration of fdtde's API reference, built from the numpydoc docstrings.

Build it with ``python -m sphinx -W -b html docs/reference build/reference`` (CI does, warnings
as errors; tests/test_reference.py).
"""

project = "fdtde"
extensions = ["sphinx.ext.autodoc", "numpydoc"]
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_typehints = "none"              # the numpydoc sections say the types, in words
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
exclude_patterns = ["_build"]
html_theme = "alabaster"
suppress_warnings = ["ref.python"]      # several modules name the same short type (Run, Preset)

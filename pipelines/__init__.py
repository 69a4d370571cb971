"""The studies behind the committed reports, and the nightly job's configuration: not part of fdtde.

Each study is a package here (``real_bench``, ``robustness``, ``diagnosis``, ``identification``):
its definitions, its driver (``python -m pipelines.<study>`` from the checkout) and its report
template. They use fdtde's public modules; fdtde never imports them (tests/test_layout.py), and the
wheel does not ship them.
"""

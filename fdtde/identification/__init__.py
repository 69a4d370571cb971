"""Model parameters from healthy logs: the valve plant's regressions (``identify``), the pump circuit's
(``pump``), the candidate terms chosen on held-out data (``terms``), and the most exciting stretch of
a long log (``stretch``)."""

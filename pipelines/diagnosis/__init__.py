"""The bank on seven faults at three sizes: ``python -m pipelines.diagnosis`` writes reports/diagnosis/."""

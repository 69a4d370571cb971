"""The documented identification experiment: ``python -m pipelines.identification`` writes reports/identification/."""

"""Estimation: the SOED differentiator, feedback-linearization quantities, the TDE residual."""

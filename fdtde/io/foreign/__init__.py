"""Logs of other tools: signal maps, the readers (MCAP of ROS 2 / protobuf / JSON, ROS 2 bags, CSV,
MATLAB, TDMS), the fast path for mapped MCAP files and the resampling onto one uniform grid.

A signal map (:mod:`~fdtde.io.foreign.signalmap`) says where each signal is and how to make it SI;
:mod:`~fdtde.io.foreign.sources` reads the raw series, :mod:`~fdtde.io.foreign.fastmap` decodes
mapped MCAP messages without the ``mcap`` library where it can, :mod:`~fdtde.io.foreign.resample`
cleans and aligns them and :mod:`~fdtde.io.foreign.mapped` streams the result chunk by chunk.
"""

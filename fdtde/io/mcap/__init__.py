"""MCAP: the format module (magic, opcodes, record walkers, decompression) and fdtde's own logs.

:mod:`~fdtde.io.mcap.format` is the one place that knows the MCAP records; under it the
whole-file reader of fdtde's logs (:mod:`~fdtde.io.mcap.reader`), where a file's chunks are
(:mod:`~fdtde.io.mcap.index`), the chunked reader (:mod:`~fdtde.io.mcap.streamed`), the writer
(:mod:`~fdtde.io.mcap.writer`, records by :mod:`~fdtde.io.mcap.records`) and the layout of an fdtde
log (:mod:`~fdtde.io.mcap.logformat`).
"""

"""Input and output: the MCAP log format, its writer and fast reader, atomic output."""

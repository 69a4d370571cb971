"""Operations: the nightly pipeline and the history database it keeps."""

"""Base utilities: atomic files and readers (fileio), numbers (numeric), the disk cache
(diskcache)."""
